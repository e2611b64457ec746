"""The paper's study as a campaign: its configuration, its jobs, and where they run.

A campaign (:class:`CampaignConfig`) is every :class:`~gcs_tau.study.job.Job` of
:func:`make_jobs`; :func:`run_jobs` runs them in this process, on a local process pool
(default: every core) or on a Dask distributed cluster, with the same records either way,
since a job is a pure function of its description. :func:`load_partial` keeps the records
an interrupted campaign already appended to ``records.jsonl`` (``--resume``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from gcs_tau.core.errors import InputError
from gcs_tau.study.job import K_LOW_DEFAULT, PAPER_EXPERIMENTS, Job, Record, run_job
from gcs_tau.study.records import sort_records
from gcs_tau.study.scenario import PAPER_STRATEGIES, SCENARIO, UAV_COUNTS, PaperScenario


@dataclass(frozen=True)
class CampaignConfig:
    """What a campaign runs. ``uavs``: fleet sizes; ``methods``: planner strategies and
    ``tau-h-pass`` (:data:`gcs_tau.study.scenario.METHODS`); ``iterations``: IterMax of the
    whole method (and of every planning of the arrival search); ``convergence_iterations``:
    global iterations of the convergence experiment. Beyond the paper: ``seeds`` PSO seeds
    per case; ``layout`` (scenario family), ``arrival`` (``shared``/``per-law``); the
    sweeps ``time_slacks`` and ``k_lows`` (every job runs at every value: one value each is
    the paper's study)."""

    cases: int = 100
    uavs: tuple[int, ...] = UAV_COUNTS
    methods: tuple[str, ...] = PAPER_STRATEGIES
    iterations: int = 150
    convergence_iterations: int = 100
    particles: int = 40
    seed: int = 1
    experiments: tuple[str, ...] = PAPER_EXPERIMENTS
    spacing: float = SCENARIO.spacing
    time_slacks: tuple[float, ...] = (SCENARIO.time_slack,)
    seed_particle: bool = False
    """Put gcs-tau's straight-line particle in every swarm (planner default); off = the paper's
    Algorithm 1, every particle random."""
    seeds: int = 1
    layout: str = SCENARIO.layout
    arrival: str = "shared"
    k_lows: tuple[float, ...] = (K_LOW_DEFAULT,)

    @property
    def scenario(self) -> PaperScenario:
        """The scenario of the first time slack (every value makes the same geometry)."""
        return PaperScenario(spacing=self.spacing, time_slack=self.time_slacks[0], layout=self.layout)


def config_dict(cfg: CampaignConfig) -> dict[str, Any]:
    """The configuration as shown in summary.md / campaign.json."""
    d = asdict(cfg)
    d["uavs"] = ",".join(map(str, cfg.uavs))
    d["methods"] = ",".join(cfg.methods)
    d["experiments"] = ",".join(cfg.experiments)
    d["time_slacks"] = ",".join(f"{x:g}" for x in cfg.time_slacks)
    d["k_lows"] = ",".join(f"{x:g}" for x in cfg.k_lows)
    return d


def make_jobs(cfg: CampaignConfig) -> list[Job]:
    """Every job of a campaign, largest fleets first (better load balance), deterministic order."""
    jobs = []
    for exp in cfg.experiments:
        iters = cfg.convergence_iterations if exp == "convergence" else cfg.iterations
        for n in sorted(cfg.uavs, reverse=True):
            for slack in cfg.time_slacks:
                for k_low in cfg.k_lows:
                    for c in range(cfg.cases):
                        for r in range(cfg.seeds):
                            for s in cfg.methods:
                                jobs.append(Job(exp, s, n, c, cfg.seed, iters, cfg.particles, cfg.spacing, slack,
                                                cfg.seed_particle, cfg.layout, cfg.arrival, k_low, r))
    return jobs


# --------------------------------------------------------------------------- executors


Progress = Callable[[Record], None]
"""Called with each record as its job finishes (in completion order)."""


def default_workers() -> int:
    """Every core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_local(jobs: Sequence[Job], workers: int | None = None, on_done: Progress | None = None) -> list[Record]:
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
        return sort_records(out)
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
    return sort_records(out)


def run_dask(jobs: Sequence[Job], scheduler: str, on_done: Progress | None = None) -> list[Record]:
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
    return sort_records(out)


def run_jobs(jobs: Sequence[Job], *, workers: int | None = None, scheduler: str | None = None,
             on_done: Progress | None = None) -> list[Record]:
    """Run ``jobs`` on Dask (``scheduler``) or on the local pool; same records either way."""
    if scheduler:
        return run_dask(jobs, scheduler, on_done)
    return run_local(jobs, workers, on_done)


def load_partial(path: str | Path, jobs: Sequence[Job]) -> dict[str, Record]:
    """Records of ``jobs`` already in a ``records.jsonl`` (one JSON record per line), by job id.

    Lines that are torn, failed (``error``) or belong to other jobs are ignored.
    """
    wanted = {j.id for j in jobs}
    out: dict[str, Record] = {}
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
