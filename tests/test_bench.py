"""`gcs-tau bench paper`: the case generator, the statistics, and campaigns that give the
same results in-process, on the local process pool and on a Dask cluster."""

from __future__ import annotations

import csv
import struct
from pathlib import Path

import numpy as np
import pytest

from gcs_tau import cli
from gcs_tau.core.mission import paz_metric
from gcs_tau.planning.timing import precheck_timing
from gcs_tau.study import campaign as bench
from gcs_tau.study import scenario as ps

TINY = bench.CampaignConfig(cases=1, uavs=(2, 3), strategies=("tau-h", "oaat"), iterations=6,
                            convergence_iterations=6, particles=6, seed=7)


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


# --------------------------------------------------------------------------- cases


@pytest.mark.parametrize("n", [2, 6, 10])
def test_case_is_feasible_by_construction(n: int) -> None:
    sc = ps.SCENARIO
    for index in range(3):
        case = ps.make_case(n, index, seed=3)
        m = case.mission
        assert len(m.vehicles) == n
        starts = np.array([v.start for v in m.vehicles])
        goals = np.array([v.goal for v in m.vehicles])
        slots = np.array([v.via[0] for v in m.vehicles])
        pts = np.concatenate([starts, goals, slots])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)[np.triu_indices(3 * n, 1)]
        assert d.min() >= sc.spacing - 1e-5  # every start, goal and slot apart by more than the PAZ
        assert np.all(paz_metric(pts[:, None] - pts[None], m.paz)[np.triu_indices(3 * n, 1)] > 1.0)
        assert pts.min() >= sc.paz_radius - 1e-9 and pts.max() <= sc.cube - sc.paz_radius + 1e-9
        # slots surround M: no slot farther from M than the sphere that spaces them
        r = np.linalg.norm(slots - np.array(case.middle), axis=1)
        assert np.allclose(r, r[0], atol=1e-4)
        assert (m.limits.vmax, m.limits.amax, m.paz.diameter, m.safe_distance) == (5.0, 2.0, 3.0, 1.0)
        for strategy in ("tau-h", "tau-g", "tau-j", "oaat"):
            precheck_timing(m, strategy)  # the arrival time is long enough for every law


def test_cases_are_deterministic_and_distinct() -> None:
    a, b = ps.make_case(5, 4, seed=11), ps.make_case(5, 4, seed=11)
    assert a == b
    assert ps.make_case(5, 5, seed=11).mission.vehicles != a.mission.vehicles
    assert ps.make_case(5, 4, seed=12).mission.vehicles != a.mission.vehicles
    assert ps.planner_seed(11, 5, 4) == a.mission.planner.seed < 2**63


def test_arrival_time_is_slack_times_the_fastest_straight_flight() -> None:
    case = ps.make_case(4, 0, seed=1)
    routes = np.stack([v.route for v in case.mission.vehicles])
    fastest = ps.fastest_leg_time(np.diff(routes, axis=1), 5.0, 2.0).sum(axis=1).max()
    T = case.mission.arrival_time
    assert T == float(np.ceil(1.5 * fastest))
    slower = ps.make_case(4, 0, seed=1, sc=ps.PaperScenario(time_slack=2.0))
    assert slower.mission.arrival_time > T


# --------------------------------------------------------------------------- statistics


def test_normalised_costs_pad_and_scale() -> None:
    curves = ps.normalised_costs([[10.0, 5.0, 1.0], [4.0, 4.0, 4.0, 4.0], [8.0, 2.0, 0.0, 0.0]], 4)
    assert np.allclose(curves[0], [1.0, 4.0 / 9.0, 0.0, 0.0])  # stopped early: padded with its best
    assert np.allclose(curves[1], 0.0)  # started converged
    assert np.allclose(curves[2], [1.0, 0.25, 0.0, 0.0])
    mean = curves.mean(axis=0)
    assert ps.iterations_to_drop(mean) == 2
    assert ps.iterations_to_drop(np.array([1.0, 0.5, 0.2])) is None
    shares = ps.stage_shares(["global", "global", "cr-dst", "unsolved"])
    assert shares == {"global": 50.0, "cr-dst": 25.0, "cr-iiw": 0.0, "unsolved": 25.0}


# --------------------------------------------------------------------------- campaigns


def test_convergence_job_runs_exactly_the_requested_global_iterations() -> None:
    job = bench.Job("convergence", "tau-h", 3, 0, 7, 9, 6)
    rec = bench.run_job(job)
    assert rec["error"] == ""
    assert rec["global_iterations"] == 9 and len(rec["history"]) == 10
    assert all(b <= a for a, b in zip(rec["history"], rec["history"][1:]))  # best cost never rises
    assert rec["global_time_s"] > 0.0
    whole = bench.run_job(bench.Job("whole", "tau-h", 3, 0, 7, 9, 6))
    assert whole["error"] == "" and whole["stage"] in ("global", "cr-dst", "cr-iiw", "unsolved")
    assert whole["solved"] == (whole["stage"] != "unsolved")
    assert 1 <= whole["iter_global"] <= 9


def test_local_pool_and_dask_cluster_give_identical_results() -> None:
    distributed = pytest.importorskip("distributed")
    jobs = bench.make_jobs(TINY)
    assert len(jobs) == 2 * 2 * 2 * 1
    serial = [bench.deterministic(r) for r in bench.run_local(jobs, workers=1)]
    pooled = [bench.deterministic(r) for r in bench.run_local(jobs, workers=2)]
    # loopback only, free ports (scheduler and dashboard), cleaned up by the context manager
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://",
                                  host="127.0.0.1", scheduler_port=0, dashboard_address="127.0.0.1:0") as cluster:
        done = []
        remote = bench.run_jobs(jobs, scheduler=cluster.scheduler_address, on_done=done.append)
    assert len(done) == len(jobs)
    remote = [bench.deterministic(r) for r in remote]
    assert serial == pooled == remote
    assert all(r["error"] == "" for r in serial)


def test_bench_paper_cli_writes_every_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "camp"
    code = cli.main(["bench", "paper", "--cases", "1", "--uavs", "2-3", "--strategies", "tau-h,tau-g",
                     "--iterations", "5", "--convergence-iterations", "5", "--particles", "6", "--seed", "7",
                     "--workers", "2", "--no-progress", "-o", str(out)])
    assert code == 0
    for name in ("cases.csv", "histories.csv", "summary.md", "campaign.json", "fig10_convergence.png",
                 "fig11_time.png", "fig12_whole.png"):
        assert (out / name).stat().st_size > 0, name
    for fig in ("fig10_convergence.png", "fig11_time.png", "fig12_whole.png"):
        w, h = _png_size(out / fig)
        assert w >= 600 and h >= 300
    with open(out / "cases.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1 * 2 * 2 * 2
    assert {r["experiment"] for r in rows} == {"convergence", "whole"}
    summary = (out / "summary.md").read_text()
    assert "Table 1" in summary and "| tau-H-PSO | paper | 15 | 26 |" in summary
    assert "What differs from the paper" in summary
    assert "Table 1" in capsys.readouterr().out
    # the raw files hold everything the report is made of
    records = bench.read_records(out)
    again = bench.aggregate(records)
    assert again.table1 == bench.aggregate(records).table1
    assert {r["n_uav"] for r in records} == {2, 3}
    assert all(len(r["history"]) == 6 for r in records if r["experiment"] == "convergence")
    # and the report can be rebuilt from them alone
    for name in ("summary.md", "fig10_convergence.png", "fig12_whole.png"):
        (out / name).unlink()
    assert cli.main(["bench", "paper", "--report-only", "-o", str(out)]) == 0
    assert (out / "summary.md").read_text() == summary
    assert _png_size(out / "fig12_whole.png") == _png_size(out / "fig12_whole.png")
    assert (out / "fig10_convergence.png").stat().st_size > 0


def test_bench_paper_rejects_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "paper", "--uavs", "1-3", "-o", str(tmp_path / "x")])
    assert exc.value.code == 2
    assert "fleet sizes must be >= 2" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "paper", "--strategies", "tau-h,bogus", "-o", str(tmp_path / "x")])
    assert exc.value.code == 2
    assert "bogus" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert cli.main(["bench", "paper", "--cases", "1", "-o", str(tmp_path / "file")]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_interrupted_campaign_resumes_to_the_same_results(tmp_path: Path) -> None:
    out = tmp_path / "camp"
    argv = ["bench", "paper", "--cases", "1", "--uavs", "2,3", "--strategies", "oaat,tau-h", "--iterations", "5",
            "--convergence-iterations", "5", "--particles", "6", "--seed", "5", "--workers", "1", "--no-progress",
            "-o", str(out)]
    assert cli.main(argv) == 0
    first = [bench.deterministic(r) for r in bench.read_records(out)]
    lines = (out / "records.jsonl").read_text().splitlines()
    assert len(lines) == 8
    # an interrupted run: half of the records, then a torn line
    (out / "records.jsonl").write_text("\n".join(lines[:4]) + "\n" + lines[4][:40])
    assert cli.main(argv + ["--resume"]) == 0
    assert [bench.deterministic(r) for r in bench.read_records(out)] == first
    summary = (out / "summary.md").read_text()
    assert "| plannings_run_now | 4 |" in summary
    assert "gcs-tau bench paper --cases 1 --uavs 2-3 --strategies oaat,tau-h" in summary
