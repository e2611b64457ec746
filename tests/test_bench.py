"""`gcs-tau bench paper`: every output file, option errors, --report-only and --resume."""

from __future__ import annotations

import csv
import json
import struct
from pathlib import Path

import pytest

from gcs_tau import cli
from gcs_tau.study.records import CASE_COLUMNS, aggregate, deterministic, read_records, sort_records


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def test_bench_paper_cli_writes_every_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "camp"
    code = cli.main(["bench", "paper", "--cases", "1", "--uavs", "2-3", "--methods", "tau-h,tau-g",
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
    # the raw files hold everything the report is made of: the records read back from the CSVs
    # are the records the run produced (records.jsonl), every column and every cost history
    records = read_records(out)
    ran = sort_records(json.loads(line) for line in (out / "records.jsonl").read_text().splitlines())
    assert [[r.get(c, "") for c in (*CASE_COLUMNS, "history")] for r in records] == \
           [[r.get(c, "") for c in (*CASE_COLUMNS, "history")] for r in ran]
    assert {r["n_uav"] for r in records} == {2, 3}
    assert all(len(r["history"]) == 6 for r in records if r["experiment"] == "convergence")
    assert aggregate(records).table1 == aggregate(ran).table1
    # and the report can be rebuilt from them alone, byte for byte
    figures = {name: (out / name).read_bytes() for name in ("fig10_convergence.png", "fig11_time.png", "fig12_whole.png")}
    for name in ("summary.md", *figures):
        (out / name).unlink()
    assert cli.main(["bench", "paper", "--report-only", "-o", str(out)]) == 0
    assert (out / "summary.md").read_text() == summary
    for name, data in figures.items():
        assert (out / name).read_bytes() == data, name


def test_bench_paper_rejects_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "paper", "--uavs", "1-3", "-o", str(tmp_path / "x")])
    assert exc.value.code == 2
    assert "fleet sizes must be >= 2" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "paper", "--methods", "tau-h,bogus", "-o", str(tmp_path / "x")])
    assert exc.value.code == 2
    assert "bogus" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert cli.main(["bench", "paper", "--cases", "1", "-o", str(tmp_path / "file")]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_interrupted_campaign_resumes_to_the_same_results(tmp_path: Path) -> None:
    out = tmp_path / "camp"
    argv = ["bench", "paper", "--cases", "1", "--uavs", "2,3", "--methods", "oaat,tau-h", "--iterations", "5",
            "--convergence-iterations", "5", "--particles", "6", "--seed", "5", "--workers", "1", "--no-progress",
            "-o", str(out)]
    assert cli.main(argv) == 0
    first = [deterministic(r) for r in read_records(out)]
    lines = (out / "records.jsonl").read_text().splitlines()
    assert len(lines) == 8
    # an interrupted run: half of the records, then a torn line
    (out / "records.jsonl").write_text("\n".join(lines[:4]) + "\n" + lines[4][:40])
    assert cli.main([*argv, "--resume"]) == 0
    assert [deterministic(r) for r in read_records(out)] == first
    summary = (out / "summary.md").read_text()
    assert "| plannings_run_now | 4 |" in summary
    assert "gcs-tau bench paper --cases 1 --uavs 2-3 --methods oaat,tau-h" in summary


def test_bench_paper_compares_the_pass_method_and_the_shortest_arrival_times(tmp_path: Path) -> None:
    out = tmp_path / "pass"
    code = cli.main(["bench", "paper", "--cases", "1", "--uavs", "2", "--methods", "tau-h,tau-h-pass",
                     "--experiments", "whole,arrival", "--iterations", "15", "--particles", "8", "--seed", "3",
                     "--workers", "1", "--no-progress", "-o", str(out)])
    assert code == 0
    records = read_records(out)
    assert {(r["experiment"], r["strategy"]) for r in records} == {
        ("whole", "tau-h"), ("whole", "tau-h-pass"), ("arrival", "tau-h"), ("arrival", "tau-h-pass")}
    times = {r["strategy"]: r["min_arrival_time"] for r in records if r["experiment"] == "arrival"}
    agg = aggregate(records)
    assert agg.arrival_ratio["tau-h-pass"][2] == pytest.approx(times["tau-h-pass"] / times["tau-h"])
    summary = (out / "summary.md").read_text()
    assert "## Beyond the paper: flying through the slots, and the shortest arrival time" in summary
    assert f"| tau-H-PSO, pass | {times['tau-h-pass']:.2f} |" in summary
    assert "--methods tau-h,tau-h-pass --experiments whole,arrival" in summary


def test_bench_paper_reports_intervals_paired_tests_and_seed_variance(tmp_path: Path) -> None:
    out = tmp_path / "stats"
    code = cli.main(["bench", "paper", "--cases", "4", "--uavs", "2", "--methods", "tau-g,tau-h", "--seeds", "2",
                     "--iterations", "8", "--convergence-iterations", "8", "--particles", "6", "--workers", "1",
                     "--no-progress", "-o", str(out)])
    assert code == 0
    records = read_records(out)
    assert {r["replicate"] for r in records} == {0, 1}
    # a second seed is another PSO run of the same case (same arrival time, other planner seed)
    whole = {(r["strategy"], r["case"], r["replicate"]): r for r in records if r["experiment"] == "whole"}
    a, b = whole[("tau-h", 0, 0)], whole[("tau-h", 0, 1)]
    assert a["arrival_time"] == b["arrival_time"] and a["planner_seed"] == b["planner_seed"]
    assert a["job"] != b["job"]
    # tau-G leaves rest with a step in acceleration, tau-H does not (Eqs. 4, 6-7)
    assert all(r["accel_start"] > 0.1 for r in records if r["experiment"] == "whole" and r["strategy"] == "tau-g")
    assert all(r["accel_start"] < 1e-9 for r in records if r["experiment"] == "whole" and r["strategy"] == "tau-h")
    summary = (out / "summary.md").read_text()
    assert "## Paired comparisons between methods on the same cases" in summary
    assert "solved by the whole method (McNemar" in summary and "| tau-G-PSO vs tau-H-PSO | " in summary
    assert "## Within- and between-case variance (2 PSO seeds per case)" in summary
    assert "## Flyability of the plans" in summary
    assert "| tau-H-PSO | 0.000 [0.000, 0.000] |" in summary  # initial acceleration of tau-H, with its interval
    # seeded statistics: rebuilding the report gives the same text
    (out / "summary.md").unlink()
    assert cli.main(["bench", "paper", "--report-only", "-o", str(out)]) == 0
    assert (out / "summary.md").read_text() == summary


def test_bench_paper_sweeps_the_time_slack_on_the_common_middle_point(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    code = cli.main(["bench", "paper", "--cases", "2", "--uavs", "3", "--methods", "tau-g,tau-h",
                     "--experiments", "whole", "--scenario", "common-middle", "--time-slack", "1.2,2",
                     "--iterations", "8", "--particles", "6", "--workers", "1", "--no-progress", "-o", str(out)])
    assert code in (0, 1)
    records = read_records(out)
    assert sorted({r["time_slack"] for r in records}) == [1.2, 2.0]
    assert all(r["scenario"] == "common-middle" and r["name"].startswith("paper-cm-") for r in records)
    # every vehicle passes the same middle point
    from gcs_tau.study.scenario import PaperScenario, make_case

    case = make_case(3, 0, 1, PaperScenario(layout="common-middle"))
    assert len({v.via for v in case.mission.vehicles}) == 1
    summary = (out / "summary.md").read_text()
    assert "## Sweep: solve rate against the time slack" in summary
    assert (out / "fig13_sweep_time_slack.png").stat().st_size > 0
    # the larger slack gives the later arrival on the same case
    t = {r["time_slack"]: r["arrival_time"] for r in records if r["case"] == 0 and r["strategy"] == "tau-h"}
    assert t[2.0] > t[1.2]
