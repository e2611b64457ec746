"""One planning of the paper's study: a :class:`Job` and :func:`run_job`, which plans it and measures it.

Two experiments as in the paper, and one beyond it:

- ``convergence`` (section 5 (1)): the global PSO alone runs exactly IterMax = 100
  iterations (no termination criterion, no CR stage) on every case; its best cost per
  iteration gives Table 1 and Fig. 10, its time for the 100 iterations Fig. 11.
- ``whole`` (section 5 (2)): the whole method, IterMax = 150 with the paper's
  termination criterion, global PSO -> CR-DST -> CR-IIW; the stage that solved each
  case and the iterations used give Fig. 12 a-d.
- ``arrival`` (not in the paper): the shortest arrival time for which the whole method
  gives a verified plan, found by ``arrival_time: auto`` with slack 1
  (:func:`gcs_tau.planning.planner.search_arrival_time`), with the peaks of that plan.

Scenario families and sweeps (beyond the paper): a job's ``layout`` (``slots`` or
``common-middle``, :data:`gcs_tau.study.scenario.LAYOUTS`), ``arrival`` (``shared``: the
case's arrival time, the same for every method; ``per-law``: each method's own shortest
verified arrival time times ``time_slack``, by ``arrival_time: auto``), the planner's
coupling floor ``k_low`` and ``replicate`` (the r-th PSO seed of the case, ``--seeds K``).

A job's ``strategy`` is a *method* (:data:`gcs_tau.study.scenario.METHODS`): a planner
strategy, or ``tau-h-pass`` (tau-H with every vehicle flying through its slot).

A *job* is one (experiment, strategy, fleet size, case) planning; :func:`run_job` is a
pure function of its :class:`Job` (wall-clock fields aside), so a campaign gives the same
records wherever its jobs run (:mod:`gcs_tau.study.campaign`).

A *record* is a flat dict (one row of ``cases.csv``, :mod:`gcs_tau.study.records`) plus
``history``, the global PSO's best cost after each iteration; keys ending in ``_s`` are
wall-clock seconds and are the only fields that differ between two runs of the same job.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from gcs_tau.study import scenario

if TYPE_CHECKING:
    from gcs_tau.core.mission import Mission
    from gcs_tau.planning.planfile import Plan
    from gcs_tau.planning.tuning import Tuning

EXPERIMENTS: tuple[str, ...] = ("convergence", "whole", "arrival")
ARRIVALS: tuple[str, ...] = ("shared", "per-law")
"""How a whole-method job's arrival time is set (see the module docstring)."""
K_LOW_DEFAULT = 0.05
"""The planner's default coupling floor (:attr:`gcs_tau.planning.tuning.Tuning.k_low`)."""
PAPER_EXPERIMENTS: tuple[str, ...] = ("convergence", "whole")
"""The paper's two experiments (a campaign's default)."""

Record = dict[str, Any]
"""One job's results: the columns of ``cases.csv`` plus ``history`` (list of float)."""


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
    spacing: float = scenario.SCENARIO.spacing
    time_slack: float = scenario.SCENARIO.time_slack
    seed_particle: bool = False
    layout: str = "slots"
    arrival: str = "shared"
    k_low: float = K_LOW_DEFAULT
    replicate: int = 0

    @property
    def id(self) -> str:
        """Every field in one string: names the job's record (resume) and its Dask task
        (the fields beyond the paper's only where they differ from their defaults)."""
        extra = "".join([f"-{self.layout}" if self.layout != "slots" else "",
                         f"-{self.arrival}" if self.arrival != "shared" else "",
                         f"-kl{self.k_low!r}" if self.k_low != K_LOW_DEFAULT else "",
                         f"-r{self.replicate}" if self.replicate else ""])
        return (f"{self.experiment}-{self.strategy}-n{self.n_uav}-c{self.case}-seed{self.seed}-it{self.iterations}"
                f"-p{self.particles}-sp{self.spacing!r}-sl{self.time_slack!r}-init{int(self.seed_particle)}{extra}")


def _base_record(job: Job, case: scenario.Case | None) -> Record:
    return {
        "experiment": job.experiment, "strategy": job.strategy, "n_uav": job.n_uav, "case": job.case,
        "name": case.name if case else "", "campaign_seed": job.seed,
        "planner_seed": case.mission.planner.seed if case else "",
        "arrival_time": case.mission.arrival_time if case else "", "particles": job.particles,
        "iter_max": job.iterations, "error": "", "job": job.id, "scenario": job.layout, "arrival": job.arrival,
        "time_slack": job.time_slack, "k_low": job.k_low, "replicate": job.replicate,
    }  # fmt: skip


def planner_tuning(job: Job, *, patience: int | None = None) -> Tuning:
    """The planner's :class:`~gcs_tau.planning.tuning.Tuning` for a job: its defaults, with the job's
    initialisation (``seed_particle``) and, for the convergence runs, a termination patience."""
    from gcs_tau.planning.tuning import Tuning

    base = replace(Tuning(), k_low=job.k_low)
    if patience is None:
        return replace(base, seed_initial=job.seed_particle)
    # every iteration runs: no stagnation exit, no smaller global budget for large fleets
    pso = replace(base.pso, patience=patience, stall=patience)
    return replace(base, seed_initial=job.seed_particle, pso=pso, full_budget_fleet=1 << 30)


def method_mission(job: Job, case: scenario.Case) -> tuple[Mission, str]:
    """The case's mission as the job's method flies it, and the planner strategy."""
    from gcs_tau.core.mission import with_via_mode

    strategy, via_mode = scenario.method_parts(job.strategy)
    mission = case.mission if via_mode == "stop" else with_via_mode(case.mission, via_mode)
    if job.replicate:
        seed = scenario.planner_seed(job.seed, job.n_uav, job.case, job.replicate)
        mission = replace(mission, planner=replace(mission.planner, seed=seed))
    return mission, strategy


def _plan_figures(plan: Plan) -> Record:
    """Fleet-wide figures of a plan: largest per-axis peaks, path length, farthest via pass,
    and the flyability figures of :func:`gcs_tau.study.flyability.plan_flyability`."""
    from gcs_tau.study.flyability import plan_flyability

    m = plan.metrics
    passes = [p["distance"] for ps in m.get("via_passes", {}).values() for p in ps]
    return {
        **plan_flyability(plan.trajectories.values()),
        "total_length": float(sum(m.get("length", {}).values())),
        "peak_velocity": max((max(v) for v in m.get("peak_velocity", {}).values()), default=""),
        "peak_acceleration": max((max(v) for v in m.get("peak_acceleration", {}).values()), default=""),
        "max_pass_distance": max(passes) if passes else "",
    }


def _run_convergence(job: Job, case: scenario.Case, rec: Record) -> None:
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
    mission, strategy = method_mission(job, case)
    plan_mission(mission, strategy=strategy, iterations=job.iterations, particles=job.particles,
                 progress=progress, tuning=planner_tuning(job, patience=job.iterations + 1), stages=("global",))
    rec["global_iterations"] = len(history) - 1
    rec["final_cost"] = history[-1] if history else ""
    rec["conflicts_at_end"] = last["conflicts"]
    rec["first_collision_free"] = last["first_free"] if last["first_free"] >= 0 else ""
    rec["global_time_s"] = marks.get("t1", math.nan) - marks.get("t0", math.nan)
    rec["history"] = history


def _run_whole(job: Job, case: scenario.Case, rec: Record) -> None:
    from gcs_tau.planning.planner import plan_mission

    mission, strategy = method_mission(job, case)
    if job.arrival == "per-law":  # this method's own shortest verified time x the slack
        mission = replace(mission, arrival_time=math.inf, arrival_slack=job.time_slack)
    plan = plan_mission(mission, strategy=strategy, iterations=job.iterations, particles=job.particles,
                        tuning=planner_tuning(job))
    m = plan.metrics
    search = m.get("arrival_search")
    if search:
        rec["arrival_time"] = plan.mission.arrival_time
        rec["min_arrival_time"] = search["minimum"] if search["minimum"] is not None else ""
        rec["arrival_plannings"] = len(search["plannings"])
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
        max_delay=float(max(m.get("delay", {"": 0.0}).values())),
        **_plan_figures(plan),
        time_global_s=wall.get("global", ""),
        time_cr_dst_s=wall.get("cr-dst", ""),
        time_cr_iiw_s=wall.get("cr-iiw", ""),
        time_verify_s=wall.get("verify", ""),
        time_total_s=wall.get("total", ""),
    )
    rec["history"] = list(m.get("global_cost_history", []))


def _run_arrival(job: Job, case: scenario.Case, rec: Record) -> None:
    from gcs_tau.planning.planner import plan_mission

    mission, strategy = method_mission(job, case)
    auto = replace(mission, arrival_time=math.inf, arrival_slack=1.0)
    t0 = time.perf_counter()
    plan = plan_mission(auto, strategy=strategy, iterations=job.iterations, particles=job.particles,
                        tuning=planner_tuning(job))
    search = plan.metrics["arrival_search"]
    rec.update(
        solved=bool(plan.solved),
        stage=plan.stage if plan.solved else "unsolved",
        last_stage=plan.stage,
        min_arrival_time=search["minimum"] if search["minimum"] is not None else "",
        arrival_bound=search["bound"],
        arrival_plannings=len(search["plannings"]),
        time_arrival_s=time.perf_counter() - t0,
        **_plan_figures(plan),
    )
    rec["history"] = list(plan.metrics.get("global_cost_history", []))


def run_job(job: Job) -> Record:
    """Generate the job's case and plan it; returns its record (``history``: global best costs).

    A failure (e.g. a planner exception) is recorded in ``error`` instead of raised, so
    one bad case never loses a campaign.
    """
    sc = scenario.PaperScenario(spacing=job.spacing, time_slack=job.time_slack, layout=job.layout)
    case = None
    rec = _base_record(job, None)
    try:
        case = scenario.make_case(job.n_uav, job.case, job.seed, sc)
        rec = _base_record(job, case)
        if job.experiment == "convergence":
            _run_convergence(job, case, rec)
        elif job.experiment == "whole":
            _run_whole(job, case, rec)
        elif job.experiment == "arrival":
            _run_arrival(job, case, rec)
        else:
            raise ValueError(f"unknown experiment {job.experiment!r}")
    except Exception as err:  # recorded, reported in summary.md
        rec["error"] = f"{type(err).__name__}: {err}".replace("\n", " ")[:500]
        rec.setdefault("history", [])
    return rec
