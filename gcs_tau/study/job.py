"""One planning of the paper's study: a :class:`Job` and :func:`run_job`, which plans it and measures it.

Two experiments, as in the paper:

- ``convergence`` (section 5 (1)): the global PSO alone runs exactly IterMax = 100
  iterations (no termination criterion, no CR stage) on every case; its best cost per
  iteration gives Table 1 and Fig. 10, its time for the 100 iterations Fig. 11.
- ``whole`` (section 5 (2)): the whole method, IterMax = 150 with the paper's
  termination criterion, global PSO -> CR-DST -> CR-IIW; the stage that solved each
  case and the iterations used give Fig. 12 a-d.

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
    from gcs_tau.planning.tuning import Tuning

EXPERIMENTS: tuple[str, ...] = ("convergence", "whole")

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

    @property
    def key(self) -> tuple[str, str, int, int]:
        return (self.experiment, self.strategy, self.n_uav, self.case)

    @property
    def id(self) -> str:
        """Every field in one string: names the job's record (resume) and its Dask task."""
        return (f"{self.experiment}-{self.strategy}-n{self.n_uav}-c{self.case}-seed{self.seed}-it{self.iterations}"
                f"-p{self.particles}-sp{self.spacing!r}-sl{self.time_slack!r}-init{int(self.seed_particle)}")


def _base_record(job: Job, case: scenario.Case | None) -> Record:
    return {
        "experiment": job.experiment, "strategy": job.strategy, "n_uav": job.n_uav, "case": job.case,
        "name": case.name if case else "", "campaign_seed": job.seed,
        "planner_seed": case.mission.planner.seed if case else "",
        "arrival_time": case.mission.arrival_time if case else "", "particles": job.particles,
        "iter_max": job.iterations, "error": "", "job": job.id,
    }  # fmt: skip


def planner_tuning(job: Job, *, patience: int | None = None) -> Tuning:
    """The planner's :class:`~gcs_tau.planning.tuning.Tuning` for a job: its defaults, with the job's
    initialisation (``seed_particle``) and, for the convergence runs, a termination patience."""
    from gcs_tau.planning.tuning import Tuning

    base = Tuning()
    if patience is None:
        return replace(base, seed_initial=job.seed_particle)
    # every iteration runs: no stagnation exit, no smaller global budget for large fleets
    pso = replace(base.pso, patience=patience, stall=patience)
    return replace(base, seed_initial=job.seed_particle, pso=pso, full_budget_fleet=1 << 30)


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
    plan_mission(case.mission, strategy=job.strategy, iterations=job.iterations, particles=job.particles,
                 progress=progress, tuning=planner_tuning(job, patience=job.iterations + 1), stages=("global",))
    rec["global_iterations"] = len(history) - 1
    rec["final_cost"] = history[-1] if history else ""
    rec["conflicts_at_end"] = last["conflicts"]
    rec["first_collision_free"] = last["first_free"] if last["first_free"] >= 0 else ""
    rec["global_time_s"] = marks.get("t1", math.nan) - marks.get("t0", math.nan)
    rec["history"] = history


def _run_whole(job: Job, case: scenario.Case, rec: Record) -> None:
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


def run_job(job: Job) -> Record:
    """Generate the job's case and plan it; returns its record (``history``: global best costs).

    A failure (e.g. a planner exception) is recorded in ``error`` instead of raised, so
    one bad case never loses a campaign.
    """
    sc = scenario.PaperScenario(spacing=job.spacing, time_slack=job.time_slack)
    case = None
    rec = _base_record(job, None)
    try:
        case = scenario.make_case(job.n_uav, job.case, job.seed, sc)
        rec = _base_record(job, case)
        if job.experiment == "convergence":
            _run_convergence(job, case, rec)
        elif job.experiment == "whole":
            _run_whole(job, case, rec)
        else:
            raise ValueError(f"unknown experiment {job.experiment!r}")
    except Exception as err:  # recorded, reported in summary.md
        rec["error"] = f"{type(err).__name__}: {err}".replace("\n", " ")[:500]
        rec.setdefault("history", [])
    return rec
