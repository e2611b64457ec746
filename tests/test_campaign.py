"""Campaigns of the paper's study: one job's planning, and the same records in-process,
on the local process pool and on a Dask cluster."""

from __future__ import annotations

from itertools import pairwise

import pytest

from gcs_tau.study import campaign
from gcs_tau.study.job import Job, run_job
from gcs_tau.study.records import deterministic

TINY = campaign.CampaignConfig(cases=1, uavs=(2, 3), methods=("tau-h", "oaat"), iterations=6,
                               convergence_iterations=6, particles=6, seed=7)


# --------------------------------------------------------------------------- campaigns


def test_convergence_job_runs_exactly_the_requested_global_iterations() -> None:
    job = Job("convergence", "tau-h", 3, 0, 7, 9, 6)
    rec = run_job(job)
    assert rec["error"] == ""
    assert rec["global_iterations"] == 9 and len(rec["history"]) == 10
    assert all(b <= a for a, b in pairwise(rec["history"]))  # best cost never rises
    assert rec["global_time_s"] > 0.0
    whole = run_job(Job("whole", "tau-h", 3, 0, 7, 9, 6))
    assert whole["error"] == "" and whole["stage"] in ("global", "cr-dst", "cr-iiw", "unsolved")
    assert whole["solved"] == (whole["stage"] != "unsolved")
    assert 1 <= whole["iter_global"] <= 9


def test_local_pool_and_dask_cluster_give_identical_results() -> None:
    distributed = pytest.importorskip("distributed")
    jobs = campaign.make_jobs(TINY)
    assert len(jobs) == 2 * 2 * 2 * 1
    serial = [deterministic(r) for r in campaign.run_local(jobs, workers=1)]
    pooled = [deterministic(r) for r in campaign.run_local(jobs, workers=2)]
    # loopback only, free ports (scheduler and dashboard), cleaned up by the context manager
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://",
                                  host="127.0.0.1", scheduler_port=0, dashboard_address="127.0.0.1:0") as cluster:
        done = []
        remote = campaign.run_jobs(jobs, scheduler=cluster.scheduler_address, on_done=done.append)
    assert len(done) == len(jobs)
    remote = [deterministic(r) for r in remote]
    assert serial == pooled == remote
    assert all(r["error"] == "" for r in serial)


def test_the_pass_method_flies_through_the_slots_of_the_same_case() -> None:
    from gcs_tau.study.scenario import METHODS, PASS_METHOD, method_parts

    assert PASS_METHOD in METHODS and method_parts(PASS_METHOD) == ("tau-h", "pass")
    assert method_parts("tau-g") == ("tau-g", "stop")
    stop = run_job(Job("whole", "tau-h", 3, 0, 7, 20, 8))
    passing = run_job(Job("whole", PASS_METHOD, 3, 0, 7, 20, 8))
    assert stop["error"] == passing["error"] == ""
    assert stop["name"] == passing["name"] and stop["arrival_time"] == passing["arrival_time"]
    assert stop["max_pass_distance"] == "" and 0.0 <= passing["max_pass_distance"] <= 1.0
    assert passing["peak_velocity"] > 0.0 and passing["peak_acceleration"] > 0.0


def test_arrival_job_finds_the_shortest_verified_time() -> None:
    rec = run_job(Job("arrival", "tau-h", 2, 0, 7, 20, 8))
    assert rec["error"] == "" and rec["solved"]
    assert rec["arrival_bound"] <= rec["min_arrival_time"] < rec["arrival_time"]  # below the case's slack-1.5 time
    assert rec["arrival_plannings"] >= 2 and rec["time_arrival_s"] > 0.0
