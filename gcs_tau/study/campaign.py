"""The paper's simulation study (section 5) as a campaign: cases -> plannings -> records -> report.

Two experiments, as in the paper:

- ``convergence`` (section 5 (1)): the global PSO alone runs exactly IterMax = 100
  iterations (no termination criterion, no CR stage) on every case; its best cost per
  iteration gives Table 1 and Fig. 10, its time for the 100 iterations Fig. 11.
- ``whole`` (section 5 (2)): the whole method, IterMax = 150 with the paper's
  termination criterion, global PSO -> CR-DST -> CR-IIW; the stage that solved each
  case and the iterations used give Fig. 12 a-d.

A *job* is one (experiment, strategy, fleet size, case) planning; :func:`run_job` is a
pure function of its :class:`Job` (wall-clock fields aside), so a campaign gives the same
records whether it runs in this process, on a local process pool (default: every core)
or on a Dask distributed cluster (:func:`run_jobs` with ``scheduler``).

Records are flat dicts (one CSV row each); keys ending in ``_s`` are wall-clock
seconds and are the only fields that differ between two runs of the same campaign.
Aggregation (:func:`aggregate`) and the report files (:func:`write_report`) work on
records only, so a report can be rebuilt from ``cases.csv`` + ``histories.csv``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcs_tau.core.errors import InputError
from gcs_tau.core.fileio import atomic_write_bytes, atomic_write_text
from gcs_tau.study import scenario as ps

EXPERIMENTS: tuple[str, ...] = ("convergence", "whole")

CASE_COLUMNS: tuple[str, ...] = (
    "experiment", "strategy", "n_uav", "case", "name", "campaign_seed", "planner_seed", "arrival_time",
    "particles", "iter_max", "job", "error",
    # convergence
    "global_iterations", "final_cost", "conflicts_at_end", "first_collision_free", "global_time_s",
    # whole
    "solved", "stage", "last_stage", "iter_global", "iter_cr_dst", "iter_cr_iiw", "conflicts_left",
    "min_separation", "min_separation_t", "min_separation_pair", "total_length", "max_delay",
    "time_global_s", "time_cr_dst_s", "time_cr_iiw_s", "time_verify_s", "time_total_s",
)  # fmt: skip
"""Columns of ``cases.csv`` (one row per job; empty where a field does not apply)."""

HISTORY_KEY = ("experiment", "strategy", "n_uav", "case")


@dataclass(frozen=True)
class CampaignConfig:
    """What a campaign runs. ``uavs``: fleet sizes; ``iterations``: IterMax of the whole
    method; ``convergence_iterations``: global iterations of the convergence experiment."""

    cases: int = 100
    uavs: tuple[int, ...] = ps.UAV_COUNTS
    strategies: tuple[str, ...] = ps.PAPER_STRATEGIES
    iterations: int = 150
    convergence_iterations: int = 100
    particles: int = 40
    seed: int = 1
    experiments: tuple[str, ...] = EXPERIMENTS
    spacing: float = ps.SCENARIO.spacing
    time_slack: float = ps.SCENARIO.time_slack
    seed_particle: bool = False
    """Put gcs-tau's straight-line particle in every swarm (planner default); off = the paper's
    Algorithm 1, every particle random."""

    @property
    def scenario(self) -> ps.PaperScenario:
        return ps.PaperScenario(spacing=self.spacing, time_slack=self.time_slack)


@dataclass(frozen=True)
class Job:
    """One planning of a campaign (picklable; everything a worker needs)."""

    experiment: str
    strategy: str
    n_uav: int
    case: int
    seed: int
    iterations: int
    particles: int
    spacing: float = ps.SCENARIO.spacing
    time_slack: float = ps.SCENARIO.time_slack
    seed_particle: bool = False

    @property
    def key(self) -> tuple[str, str, int, int]:
        return (self.experiment, self.strategy, self.n_uav, self.case)

    @property
    def id(self) -> str:
        """Every field in one string: names the job's record (resume) and its Dask task."""
        return (f"{self.experiment}-{self.strategy}-n{self.n_uav}-c{self.case}-seed{self.seed}-it{self.iterations}"
                f"-p{self.particles}-sp{self.spacing!r}-sl{self.time_slack!r}-init{int(self.seed_particle)}")


def make_jobs(cfg: CampaignConfig) -> list[Job]:
    """Every job of a campaign, largest fleets first (better load balance), deterministic order."""
    jobs = []
    for exp in cfg.experiments:
        iters = cfg.convergence_iterations if exp == "convergence" else cfg.iterations
        for n in sorted(cfg.uavs, reverse=True):
            for c in range(cfg.cases):
                for s in cfg.strategies:
                    jobs.append(Job(exp, s, n, c, cfg.seed, iters, cfg.particles, cfg.spacing, cfg.time_slack,
                                    cfg.seed_particle))
    return jobs


# --------------------------------------------------------------------------- one job


def _base_record(job: Job, case: ps.Case | None) -> dict[str, Any]:
    return {
        "experiment": job.experiment, "strategy": job.strategy, "n_uav": job.n_uav, "case": job.case,
        "name": case.name if case else "", "campaign_seed": job.seed,
        "planner_seed": case.mission.planner.seed if case else "",
        "arrival_time": case.mission.arrival_time if case else "", "particles": job.particles,
        "iter_max": job.iterations, "error": "", "job": job.id,
    }  # fmt: skip


def planner_tuning(job: Job, *, patience: int | None = None) -> Any:
    """The planner's :class:`~gcs_tau.planning.planner.Tuning` for a job: its defaults, with the job's
    initialisation (``seed_particle``) and, for the convergence runs, a termination patience."""
    from dataclasses import replace

    from gcs_tau.planning.tuning import Tuning

    base = Tuning()
    if patience is None:
        return replace(base, seed_initial=job.seed_particle)
    # every iteration runs: no stagnation exit, no smaller global budget for large fleets
    pso = replace(base.pso, patience=patience, stall=patience)
    return replace(base, seed_initial=job.seed_particle, pso=pso, full_budget_fleet=1 << 30)


def _run_convergence(job: Job, case: ps.Case, rec: dict[str, Any]) -> None:
    from gcs_tau.planning.planner import plan_mission

    history: list[float] = []
    marks: dict[str, float] = {}
    last = {"conflicts": -1, "first_free": -1}

    def progress(stage: str, it: int, cost: float, conflicts: int) -> None:
        now = time.perf_counter()
        if it == 0:
            marks["t0"] = now
        history.append(float(cost))
        last["conflicts"] = int(conflicts)
        if conflicts == 0 and last["first_free"] < 0:
            last["first_free"] = it
        marks["t1"] = now

    # the global PSO alone, patience > IterMax: the paper's "only the global PSO iterates 100 times"
    plan_mission(case.mission, strategy=job.strategy, iterations=job.iterations, particles=job.particles,
                 progress=progress, tuning=planner_tuning(job, patience=job.iterations + 1), stages=("global",))
    rec["global_iterations"] = len(history) - 1
    rec["final_cost"] = history[-1] if history else ""
    rec["conflicts_at_end"] = last["conflicts"]
    rec["first_collision_free"] = last["first_free"] if last["first_free"] >= 0 else ""
    rec["global_time_s"] = marks.get("t1", math.nan) - marks.get("t0", math.nan)
    rec["history"] = history


def _run_whole(job: Job, case: ps.Case, rec: dict[str, Any]) -> None:
    from gcs_tau.planning.planner import plan_mission

    plan = plan_mission(case.mission, strategy=job.strategy, iterations=job.iterations, particles=job.particles,
                        tuning=planner_tuning(job))
    m = plan.metrics
    its = m.get("iterations", {})
    wall = m.get("wall_time_s", {})
    sep = m.get("min_separation") or {}
    rec.update(
        solved=bool(plan.solved),
        stage=plan.stage if plan.solved else "unsolved",
        last_stage=plan.stage,
        iter_global=its.get("global", ""),
        iter_cr_dst=its.get("cr-dst", ""),
        iter_cr_iiw=its.get("cr-iiw", ""),
        conflicts_left=m.get("conflicts_left", ""),
        min_separation=sep.get("value", ""),
        min_separation_t=sep.get("t", ""),
        min_separation_pair="-".join(sep.get("pair", [])),
        total_length=float(sum(m.get("length", {}).values())),
        max_delay=float(max(m.get("delay", {"": 0.0}).values())),
        time_global_s=wall.get("global", ""),
        time_cr_dst_s=wall.get("cr-dst", ""),
        time_cr_iiw_s=wall.get("cr-iiw", ""),
        time_verify_s=wall.get("verify", ""),
        time_total_s=wall.get("total", ""),
    )
    rec["history"] = list(m.get("global_cost_history", []))


def run_job(job: Job) -> dict[str, Any]:
    """Generate the job's case and plan it; returns its record (``history``: global best costs).

    A failure (e.g. a planner exception) is recorded in ``error`` instead of raised, so
    one bad case never loses a campaign.
    """
    sc = ps.PaperScenario(spacing=job.spacing, time_slack=job.time_slack)
    case = None
    rec = _base_record(job, None)
    try:
        case = ps.make_case(job.n_uav, job.case, job.seed, sc)
        rec = _base_record(job, case)
        if job.experiment == "convergence":
            _run_convergence(job, case, rec)
        elif job.experiment == "whole":
            _run_whole(job, case, rec)
        else:
            raise ValueError(f"unknown experiment {job.experiment!r}")
    except Exception as err:  # noqa: BLE001 - recorded, reported in summary.md
        rec["error"] = f"{type(err).__name__}: {err}".replace("\n", " ")[:500]
        rec.setdefault("history", [])
    return rec


# --------------------------------------------------------------------------- executors


Progress = Callable[[dict[str, Any]], None]


def _sorted(records: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    order = {e: i for i, e in enumerate(EXPERIMENTS)}
    return sorted(records, key=lambda r: (order.get(r["experiment"], 99), r["strategy"], r["n_uav"], r["case"]))


def default_workers() -> int:
    """Every core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_local(jobs: Sequence[Job], workers: int | None = None, on_done: Progress | None = None) -> list[dict[str, Any]]:
    """Run ``jobs`` on a local process pool (``workers`` processes, default every core).

    ``workers == 1`` runs in this process. Records come back sorted by key.
    """
    workers = default_workers() if workers is None else workers
    out = []
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            rec = run_job(job)
            out.append(rec)
            if on_done:
                on_done(rec)
        return _sorted(out)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = [pool.submit(run_job, job) for job in jobs]
        try:
            for fut in as_completed(futures):
                rec = fut.result()
                out.append(rec)
                if on_done:
                    on_done(rec)
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)  # running jobs finish (seconds), queued ones never start
            raise
    return _sorted(out)


def run_dask(jobs: Sequence[Job], scheduler: str, on_done: Progress | None = None) -> list[dict[str, Any]]:
    """Run ``jobs`` on the Dask distributed cluster at ``scheduler`` (``tcp://host:port``).

    Needs the optional extra ``dask`` (``pip install 'gcs-tau[dask]'``); the workers must
    be able to import ``gcs_tau``. Records come back sorted by key.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError("--scheduler needs Dask distributed: pip install 'gcs-tau[dask]'") from None
    try:
        client = Client(scheduler, timeout=30, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        raise InputError(f"--scheduler {scheduler!r}: cannot connect to a Dask scheduler there: {err}") from None
    out = []
    try:
        keys = [f"gcs-tau-bench-{j.id}" for j in jobs]
        futures = client.map(run_job, list(jobs), key=keys, pure=False)
        for fut in as_completed(futures, loop=client.loop):
            rec = fut.result()
            out.append(rec)
            if on_done:
                on_done(rec)
            fut.release()
    finally:
        client.close()
    return _sorted(out)


def run_jobs(jobs: Sequence[Job], *, workers: int | None = None, scheduler: str | None = None,
             on_done: Progress | None = None) -> list[dict[str, Any]]:
    """Run ``jobs`` on Dask (``scheduler``) or on the local pool; same records either way."""
    if scheduler:
        return run_dask(jobs, scheduler, on_done)
    return run_local(jobs, workers, on_done)


def load_partial(path: str | Path, jobs: Sequence[Job]) -> dict[str, dict[str, Any]]:
    """Records of ``jobs`` already in a ``records.jsonl`` (one JSON record per line), by job id.

    Lines that are torn, failed (``error``) or belong to other jobs are ignored.
    """
    wanted = {j.id for j in jobs}
    out: dict[str, dict[str, Any]] = {}
    p = Path(path)
    if not p.exists():
        return out
    for line in p.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and rec.get("job") in wanted and not rec.get("error"):
            out[rec["job"]] = rec
    return out


def deterministic(rec: dict[str, Any]) -> dict[str, Any]:
    """A record without its wall-clock fields (``*_s``): equal for equal campaigns."""
    return {k: v for k, v in rec.items() if not k.endswith("_s")}


# --------------------------------------------------------------------------- raw files


def _cell(v: Any) -> str:
    if v is None or v == "":
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def cases_csv(records: Sequence[dict[str, Any]]) -> str:
    """``cases.csv``: one row per job, :data:`CASE_COLUMNS`."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CASE_COLUMNS)
    for r in records:
        w.writerow([_cell(r.get(c, "")) for c in CASE_COLUMNS])
    return buf.getvalue()


def histories_csv(records: Sequence[dict[str, Any]]) -> str:
    """``histories.csv``: per job, the global PSO's best cost after iteration 0, 1, ... (wide)."""
    width = max([len(r.get("history", [])) for r in records] + [0])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(HISTORY_KEY) + [f"c{i}" for i in range(width)])
    for r in records:
        h = r.get("history", [])
        w.writerow([r[k] for k in HISTORY_KEY] + [repr(float(x)) for x in h] + [""] * (width - len(h)))
    return buf.getvalue()


def _parse(v: str) -> Any:
    if v == "":
        return ""
    if v in ("true", "false"):
        return v == "true"
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def read_records(folder: str | Path) -> list[dict[str, Any]]:
    """Records back from ``cases.csv`` and ``histories.csv`` of a campaign folder."""
    root = Path(folder)
    try:
        with open(root / "cases.csv", encoding="utf-8", newline="") as fh:
            rows = list(csv.DictReader(fh))
        with open(root / "histories.csv", encoding="utf-8", newline="") as fh:
            hrows = list(csv.reader(fh))
    except FileNotFoundError as err:
        raise InputError(f"{folder}: not a campaign folder ({err.filename} missing)") from None
    hist = {}
    for row in hrows[1:]:
        key = (row[0], row[1], int(row[2]), int(row[3]))
        hist[key] = [float(x) for x in row[4:] if x != ""]
    out = []
    for row in rows:
        rec = {k: _parse(v) for k, v in row.items()}
        for k in CASE_COLUMNS:  # files from an older gcs-tau may lack newer columns
            rec.setdefault(k, "")
        for k in ("name", "strategy", "experiment", "stage", "last_stage", "min_separation_pair", "error", "job"):
            rec[k] = row.get(k, "")
        rec["history"] = hist.get((rec["experiment"], rec["strategy"], rec["n_uav"], rec["case"]), [])
        out.append(rec)
    return _sorted(out)


# --------------------------------------------------------------------------- aggregation (pure)


@dataclass
class Aggregate:
    """Per strategy and fleet size: everything the tables and figures show.

    ``mean_curve[s][n]`` (iterations+1,) mean normalised cost; ``table1[s][n]`` first
    iteration with mean normalised cost <= 0.1; ``time100[s][n]`` mean seconds of the
    convergence run's global iterations (normalised to 100 iterations); ``shares[s][n]``
    % solved per stage; ``iters[s][n]`` mean global iterations of the whole method.
    """

    uavs: list[int]
    strategies: list[str]
    mean_curve: dict[str, dict[int, np.ndarray]] = field(default_factory=dict)
    table1: dict[str, dict[int, int | None]] = field(default_factory=dict)
    time100: dict[str, dict[int, float]] = field(default_factory=dict)
    shares: dict[str, dict[int, dict[str, float]]] = field(default_factory=dict)
    iters: dict[str, dict[int, float]] = field(default_factory=dict)
    counts: dict[str, dict[str, dict[int, int]]] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    min_sep: dict[str, dict[int, float]] = field(default_factory=dict)
    first_free: dict[str, dict[int, float]] = field(default_factory=dict)
    """Mean first global iteration whose best solution is collision-free (convergence runs that found one)."""
    free_share: dict[str, dict[int, float]] = field(default_factory=dict)
    """% of convergence runs collision-free after their iterations."""


def aggregate(records: Sequence[dict[str, Any]]) -> Aggregate:
    """Table 1, Figs. 10-12 figures from the records (errors are listed and left out)."""
    good = [r for r in records if not r.get("error")]
    agg = Aggregate(sorted({int(r["n_uav"]) for r in records}), _strategy_order({r["strategy"] for r in records}))
    agg.errors = [f"{r['experiment']} {r['strategy']} n={r['n_uav']} case {r['case']}: {r['error']}"
                  for r in records if r.get("error")]
    for s in agg.strategies:
        for name in ("mean_curve", "table1", "time100", "shares", "iters", "min_sep", "first_free", "free_share"):
            getattr(agg, name)[s] = {}
        agg.counts[s] = {"convergence": {}, "whole": {}}
        for n in agg.uavs:
            conv = [r for r in good if r["experiment"] == "convergence" and r["strategy"] == s and r["n_uav"] == n]
            whole = [r for r in good if r["experiment"] == "whole" and r["strategy"] == s and r["n_uav"] == n]
            agg.counts[s]["convergence"][n] = len(conv)
            agg.counts[s]["whole"][n] = len(whole)
            if conv:
                length = max(len(r["history"]) for r in conv)
                curve = ps.normalised_costs([r["history"] for r in conv], length).mean(axis=0)
                agg.mean_curve[s][n] = curve
                agg.table1[s][n] = ps.iterations_to_drop(curve)
                times = [float(r["global_time_s"]) * 100.0 / max(int(r["global_iterations"]), 1)
                         for r in conv if r.get("global_time_s") not in ("", None)]
                times = [t for t in times if math.isfinite(t)]
                agg.time100[s][n] = float(np.mean(times)) if times else math.nan
                ff = [float(r["first_collision_free"]) for r in conv if r.get("first_collision_free") != ""]
                agg.first_free[s][n] = float(np.mean(ff)) if ff else math.nan
                agg.free_share[s][n] = 100.0 * len(ff) / len(conv)
            if whole:
                agg.shares[s][n] = ps.stage_shares([r["stage"] for r in whole])
                agg.iters[s][n] = float(np.mean([float(r["iter_global"]) for r in whole]))
                seps = [float(r["min_separation"]) for r in whole if r.get("solved") and r["min_separation"] != ""]
                agg.min_sep[s][n] = float(np.mean(seps)) if seps else math.nan
    return agg


def _strategy_order(names: Iterable[str]) -> list[str]:
    pref = ["oaat", "tau-g", "tau-j", "tau-h"]
    return sorted(names, key=lambda s: (pref.index(s) if s in pref else 99, s))


# --------------------------------------------------------------------------- figures


STRATEGY_COLORS: dict[str, str] = {"oaat": "tab:blue", "tau-g": "tab:orange", "tau-j": "tab:purple", "tau-h": "tab:green"}
"""One colour per method in every figure."""


def _fig10(agg: Aggregate) -> Any:
    from matplotlib.figure import Figure

    n = len(agg.uavs)
    cols = min(3, max(n, 1))
    rows = max(1, math.ceil(n / cols))
    fig = Figure(figsize=(max(4.2 * cols, 7.0), 3.2 * rows + 0.4), dpi=100, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for i, u in enumerate(agg.uavs):
        ax = axes[i // cols][i % cols]
        for s in agg.strategies:
            if u in agg.mean_curve.get(s, {}):
                ax.plot(agg.mean_curve[s][u], lw=1.5, label=ps.STRATEGY_LABELS.get(s, s), color=STRATEGY_COLORS.get(s))
        ax.axhline(0.1, color="k", ls=":", lw=1, label="90 % reduction")
        ax.set_title(f"N_UAV = {u}")
        ax.set_xlabel("iteration")
        ax.set_ylabel("mean normalised cost")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].set_visible(False)
    fig.suptitle("Fig. 10: reduction of the mean normalised cost with successive global iterations")
    return fig


def _line(ax: Any, agg: Aggregate, table: dict[str, dict[int, float]], *, skip: Sequence[str] = ()) -> None:
    for s in agg.strategies:
        if s in skip:
            continue
        xs = [u for u in agg.uavs if u in table.get(s, {})]
        ys = [table[s][u] for u in xs]
        if xs:
            ax.plot(xs, ys, "o-", lw=1.5, label=ps.STRATEGY_LABELS.get(s, s), color=STRATEGY_COLORS.get(s))
    ax.set_xlabel("N_UAV")
    ax.set_xticks(agg.uavs)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def _fig11(agg: Aggregate) -> Any:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.5, 4.5), dpi=100, layout="constrained")
    ax = fig.add_subplot()
    _line(ax, agg, agg.time100)
    ax.set_ylabel("mean time of 100 global iterations (s)")
    ax.set_title("Fig. 11: mean execution time depending on N_UAV")
    return fig


def _fig12(agg: Aggregate) -> Any:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 8), dpi=100, layout="constrained")
    axes = fig.subplots(2, 2)

    def share(stage: str) -> dict[str, dict[int, float]]:
        return {s: {u: v[stage] for u, v in agg.shares.get(s, {}).items()} for s in agg.strategies}

    _line(axes[0][0], agg, share("global"))
    axes[0][0].set_ylabel("Pct_solv (%)")
    axes[0][0].set_title("(a) cases solved in the global PSO")
    _line(axes[0][1], agg, agg.iters)
    axes[0][1].set_ylabel("N_iter")
    axes[0][1].set_title("(b) mean global PSO iterations per case")
    _line(axes[1][0], agg, share("cr-dst"), skip=("oaat",))
    axes[1][0].set_ylabel("Pct_solv (%)")
    axes[1][0].set_title("(c) cases solved by CR-DST (none for OAAT: delays are global)")
    _line(axes[1][1], agg, share("cr-iiw"))
    axes[1][1].set_ylabel("Pct_solv (%)")
    axes[1][1].set_title("(d) cases solved by CR-IIW")
    for ax in (axes[0][0], axes[1][0], axes[1][1]):
        ax.set_ylim(-3, 103)
    fig.suptitle("Fig. 12: performance of the whole trajectory generation methods")
    return fig


def _save_png(fig: Any, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    atomic_write_bytes(path, buf.getvalue())


# --------------------------------------------------------------------------- summary.md


def _fmt_int(v: int | None) -> str:
    return "-" if v is None else str(v)


def _fmt_f(v: float | None, nd: int = 2) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def table1_markdown(agg: Aggregate) -> str:
    """Table 1, ours beside the paper's, as a Markdown table."""
    head = "| method | source | " + " | ".join(str(u) for u in agg.uavs) + " |"
    sep = "|---|---|" + "---|" * len(agg.uavs)
    rows = [head, sep]
    for s in agg.strategies:
        label = ps.STRATEGY_LABELS.get(s, s)
        rows.append(f"| {label} | gcs-tau | " + " | ".join(_fmt_int(agg.table1.get(s, {}).get(u)) for u in agg.uavs) + " |")
        if s in ps.PAPER_TABLE1:
            paper = dict(zip(ps.UAV_COUNTS, ps.PAPER_TABLE1[s]))
            rows.append(f"| {label} | paper | " + " | ".join(_fmt_int(paper.get(u)) for u in agg.uavs) + " |")
    return "\n".join(rows)


def _table(agg: Aggregate, title: str, value: Callable[[str, int], str]) -> str:
    rows = [f"| {title} | " + " | ".join(str(u) for u in agg.uavs) + " |", "|---|" + "---|" * len(agg.uavs)]
    for s in agg.strategies:
        rows.append(f"| {ps.STRATEGY_LABELS.get(s, s)} | " + " | ".join(value(s, u) for u in agg.uavs) + " |")
    return "\n".join(rows)


def comparison_notes(agg: Aggregate) -> list[str]:
    """Statements computed from the numbers (no hand-written verdicts)."""
    notes = []
    t1 = agg.table1
    if "tau-h" in t1 and "tau-g" in t1:
        both = [u for u in agg.uavs if t1["tau-h"].get(u) is not None and t1["tau-g"].get(u) is not None]
        fewer = [u for u in both if t1["tau-h"][u] < t1["tau-g"][u]]
        paper = [u for u in both if u in ps.UAV_COUNTS and ps.PAPER_TABLE1["tau-h"][u - 2] < ps.PAPER_TABLE1["tau-g"][u - 2]]
        notes.append(f"Table 1: tau-H-PSO reached the 90 % cost reduction in fewer global iterations than tau-G-PSO "
                     f"for {len(fewer)} of {len(both)} fleet sizes (N_UAV = {', '.join(map(str, fewer)) or 'none'}); "
                     f"in the paper for {len(paper)} of {len(both)}.")
    if "tau-h" in t1 and "oaat" in t1:
        both = [u for u in agg.uavs if t1["tau-h"].get(u) is not None and t1["oaat"].get(u) is not None]
        fewer = [u for u in both if t1["tau-h"][u] < t1["oaat"][u]]
        notes.append(f"Table 1: tau-H-PSO needed fewer iterations than OAAT-PSO for {len(fewer)} of {len(both)} "
                     f"fleet sizes (paper: tau-H-PSO fewer or equal for every size).")
    for s in agg.strategies:
        curve = agg.table1.get(s, {})
        vals = [curve[u] for u in agg.uavs if curve.get(u) is not None]
        if len(vals) >= 2:
            notes.append(f"Table 1: {ps.STRATEGY_LABELS.get(s, s)} needs {vals[0]} iterations at N_UAV = {agg.uavs[0]} "
                         f"and {vals[-1]} at N_UAV = {agg.uavs[-1]} (paper: iterations grow with N_UAV, then level off).")
    if agg.time100:
        for s in agg.strategies:
            t = agg.time100.get(s, {})
            if t:
                notes.append(f"Fig. 11: {ps.STRATEGY_LABELS.get(s, s)}: 100 global iterations take "
                             f"{_fmt_f(t.get(agg.uavs[0]))} s at N_UAV = {agg.uavs[0]} and "
                             f"{_fmt_f(t.get(agg.uavs[-1]))} s at N_UAV = {agg.uavs[-1]} (mean per case).")
    for s in agg.strategies:
        sh = agg.shares.get(s, {})
        if sh:
            g = [sh[u]["global"] for u in agg.uavs if u in sh]
            uns = sum(sh[u]["unsolved"] for u in agg.uavs if u in sh)
            notes.append(f"Fig. 12: {ps.STRATEGY_LABELS.get(s, s)} solved {min(g):.0f}-{max(g):.0f} % of the cases in "
                         f"the global PSO across fleet sizes; unsolved after every stage: "
                         f"{'none' if uns == 0 else 'some (see the table)'}.")
    return notes


def summary_markdown(agg: Aggregate, cfg: dict[str, Any], run: dict[str, Any]) -> str:
    """``summary.md``: configuration, Table 1 beside the paper, figure links, Fig. 11/12 tables, notes."""
    L = ["# gcs-tau bench paper: reproduction of section 5 of the tau-H-PSO paper", ""]
    L += [f"Command: `{run.get('command', '')}`", ""]
    L += ["| setting | value |", "|---|---|"]
    for k, v in cfg.items():
        L.append(f"| {k} | {v} |")
    for k, v in run.items():
        if k != "command":
            L.append(f"| {k} | {v} |")
    L += ["", "## Table 1: global PSO iterations until the mean normalised cost has dropped by 90 %", "",
          "Convergence experiment: the global PSO alone, exactly "
          f"{cfg.get('convergence_iterations')} iterations per case; '-' = never reached.", "",
          table1_markdown(agg), "",
          "Penalty-free view of the same runs: the mean first iteration whose best solution is "
          "collision-free (over the runs that found one)", "",
          _table(agg, "method \\ N_UAV", lambda s, u: _fmt_f(agg.first_free.get(s, {}).get(u), 1)), "",
          "and the % of runs whose best solution was collision-free at the end", "",
          _table(agg, "method \\ N_UAV", lambda s, u: _fmt_f(agg.free_share.get(s, {}).get(u), 0)), "",
          "![Fig. 10](fig10_convergence.png)", "",
          "## Fig. 11: mean time of 100 global iterations (s)", "",
          _table(agg, "method \\ N_UAV", lambda s, u: _fmt_f(agg.time100.get(s, {}).get(u), 3)), "",
          "![Fig. 11](fig11_time.png)", "",
          "## Fig. 12: the whole method (IterMax "
          f"{cfg.get('iterations')}, stop 5 iterations after a collision-free solution stops improving)", ""]
    for stage, title in (("global", "(a) % solved in the global PSO"), ("cr-dst", "(c) % solved by CR-DST"),
                         ("cr-iiw", "(d) % solved by CR-IIW"), ("unsolved", "% not solved by any stage")):
        L += [f"{title}", "", _table(agg, "method \\ N_UAV",
                                     lambda s, u: _fmt_f(agg.shares.get(s, {}).get(u, {}).get(stage), 0)), ""]
    L += ["(b) mean global PSO iterations per case", "",
          _table(agg, "method \\ N_UAV", lambda s, u: _fmt_f(agg.iters.get(s, {}).get(u), 1)), "",
          "Mean verified minimum separation of the solved plans (m)", "",
          _table(agg, "method \\ N_UAV", lambda s, u: _fmt_f(agg.min_sep.get(s, {}).get(u), 2)), "",
          "![Fig. 12](fig12_whole.png)", "", "## Comparison with the paper (computed from the numbers above)", ""]
    L += [f"- {n}" for n in comparison_notes(agg)]
    init = ("every swarm starts with gcs-tau's straight-line particle (--seed-particle), so a case whose "
            "straight legs are already collision-free converges at once" if cfg.get("seed_particle") else
            "every particle starts at random, as the paper's Algorithm 1 (gcs-tau's planner by default also "
            "seeds one straight-line particle; --seed-particle turns that on)")
    L += ["", "## What differs from the paper", ""] + [f"- {d}" for d in DIFFERENCES] + [f"- Initialisation: {init}."]
    if agg.errors:
        L += ["", f"## Failed jobs ({len(agg.errors)})", ""] + [f"- {e}" for e in agg.errors[:50]]
    L.append("")
    return "\n".join(L)


DIFFERENCES: tuple[str, ...] = (
    "Cases: the paper does not publish its cases or how it made them; ours come from "
    "`gcs_tau.study.scenario.make_case` (seeded; documented in docs/benchmarks.md): slots around M instead of one "
    "common middle point, all starts/goals/slots at least the spacing apart, arrival time = slack x the "
    "fastest straight-leg flight. Absolute numbers therefore cannot match; the comparison is between methods.",
    "Normalised cost: per case (f(m) - f(IterMax)) / (f(0) - f(IterMax)), averaged over cases; Table 1 is the "
    "first iteration where that mean is <= 0.1. The paper cites [24] for its normalisation without restating it.",
    "PSO: swarm size, inertia schedule (0.9 -> 0.4), phi1 = phi2 = 2, velocity clamp and cost weights are the "
    "planner's documented defaults (gcs_tau.planning.planner.Tuning); the paper does not give its values.",
    "OAAT-PSO: straight segments with the tau-H time law, delays optimised in its global stage (the paper's "
    "'global OAAT-PSO is a combination of the global optimisation and CR-DST'), so it has no CR-DST share.",
    "Timing: Python/numpy on this machine's cores (the campaign's worker processes share the CPU with each "
    "other), not MATLAB R2013a on a 2.6 GHz Core i5-3230M; Fig. 11 compares methods, not machines.",
    "Feasibility is decided on the planner's conservative grid and confirmed by the continuous-time "
    "verifier; a case counts as solved only when the verifier accepts the plan.",
)


def write_report(folder: str | Path, records: Sequence[dict[str, Any]], cfg: dict[str, Any],
                 run: dict[str, Any]) -> Aggregate:
    """Write ``cases.csv``, ``histories.csv``, the figures and ``summary.md`` into ``folder``."""
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    records = _sorted(records)
    atomic_write_text(root / "cases.csv", cases_csv(records))
    atomic_write_text(root / "histories.csv", histories_csv(records))
    agg = aggregate(records)
    if any(agg.mean_curve.values()):
        _save_png(_fig10(agg), root / "fig10_convergence.png")
        _save_png(_fig11(agg), root / "fig11_time.png")
    if any(agg.shares.values()):
        _save_png(_fig12(agg), root / "fig12_whole.png")
    atomic_write_text(root / "summary.md", summary_markdown(agg, cfg, run))
    atomic_write_text(root / "campaign.json", json.dumps({"config": cfg, "run": run}, indent=2) + "\n")
    return agg


def config_dict(cfg: CampaignConfig) -> dict[str, Any]:
    """The configuration as shown in summary.md / campaign.json."""
    d = asdict(cfg)
    d["uavs"] = ",".join(map(str, cfg.uavs))
    d["strategies"] = ",".join(cfg.strategies)
    d["experiments"] = ",".join(cfg.experiments)
    return d
