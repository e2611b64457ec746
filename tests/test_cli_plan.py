"""`gcs-tau plan` and `gcs-tau check`: outputs, files and exit codes (0 / 1 / 2)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs_tau.cli import main
from gcs_tau.commands._planner_options import add_planner_arguments, planner_overrides

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
PAPER = str(MISSIONS / "paper-5uav.yaml")

UNSOLVABLE = """\
name: corridor-swap
arrival_time: 20.0
limits: {vmax: 5.0, amax: 2.0}
paz: {diameter: 3.0, height: 3.0}
safe_distance: 1.0
geofence: {min: [0.0, 9.9, 9.9], max: [30.0, 10.1, 10.1]}   # a corridor too narrow to pass
planner: {particles: 8, iterations: 10, seed: 2}
vehicles:
  - {id: a, start: [2.0, 10.0, 10.0], goal: [22.0, 10.0, 10.0]}
  - {id: b, start: [22.0, 10.0, 10.0], goal: [2.0, 10.0, 10.0]}
"""


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "paper.json"
    assert main(["plan", PAPER, "-o", str(out), "-q"]) == 0
    return out


def test_plan_writes_a_plan_and_prints_the_summary(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["plan", PAPER, "-o", str(out)]) == 0
    captured = capsys.readouterr()
    for vid in ("uav1", "uav2", "uav3", "uav4", "uav5"):
        assert f"\n{vid} " in captured.out
    assert "min separation" in captured.out and "solved at stage global" in captured.out
    # the progress bar goes to stderr: stage, iteration of IterMax, conflicts left, time left
    assert "global 0/150 it" in captured.err and "conflicts left" in captured.err and "ETA <=" in captured.err
    doc = json.loads(out.read_text())
    assert doc["solved"] is True and len(doc["vehicles"]) == 5


def test_check_accepts_a_fresh_plan(planned, capsys):
    assert main(["check", str(planned)]) == 0
    out = capsys.readouterr().out
    assert "VALID" in out and "INVALID" not in out
    assert main(["check", str(planned), "--mission", PAPER]) == 0


def test_same_seed_same_file_bytes(planned, tmp_path):
    again = tmp_path / "again.json"
    assert main(["plan", PAPER, "-o", str(again), "-q"]) == 0
    assert again.read_bytes() == planned.read_bytes()
    other = tmp_path / "other.json"
    assert main(["plan", PAPER, "-o", str(other), "-q", "--seed", "9"]) == 0
    assert other.read_bytes() != planned.read_bytes()


def test_timings_are_written_only_on_request(tmp_path):
    out = tmp_path / "t.json"
    assert main(["plan", PAPER, "-o", str(out), "-q", "--timings"]) == 0
    assert "total" in json.loads(out.read_text())["metrics"]["wall_time_s"]


def test_unsolved_writes_nothing_unless_allowed(tmp_path, capsys):
    mission = tmp_path / "m.yaml"
    mission.write_text(UNSOLVABLE)
    out = tmp_path / "p.json"
    assert main(["plan", str(mission), "-o", str(out), "-q"]) == 1
    assert not out.exists()
    assert "no collision-free plan found" in capsys.readouterr().err
    assert main(["plan", str(mission), "-o", str(out), "-q", "--allow-unsolved"]) == 1
    doc = json.loads(out.read_text())
    assert doc["solved"] is False and doc["stage"] == "cr-iiw"
    capsys.readouterr()
    assert main(["check", str(out)]) == 1
    report = capsys.readouterr().out
    assert "INVALID" in report and '"solved": false' in report and "a and b: inside each other's PAZ" in report


def test_check_detects_edits(planned, tmp_path, capsys):
    doc = json.loads(planned.read_text())
    doc["vehicles"][0]["segments"][0]["k"][1] = 0.99
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(doc))
    assert main(["check", str(edited)]) == 1
    assert "plan was edited after planning" in capsys.readouterr().out
    other = tmp_path / "other.yaml"
    other.write_text(Path(PAPER).read_text().replace("arrival_time: 40.0", "arrival_time: 45.0"))
    assert main(["check", str(planned), "--mission", str(other)]) == 1
    assert "differs from the one the plan was made for (fields: arrival_time)" in capsys.readouterr().out


def test_bad_input_exits_2_with_the_field(planned, tmp_path, capsys):
    assert main(["plan", str(tmp_path / "none.yaml"), "-o", str(tmp_path / "p.json")]) == 2
    assert "gcs-tau plan: error:" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text(Path(PAPER).read_text().replace("goal: [25.0, 27.0, 26.0]", "goal: [25.0, 27.0]"))
    assert main(["plan", str(bad), "-o", str(tmp_path / "p.json")]) == 2
    assert "vehicles[0].goal: expected a point of 3 numbers" in capsys.readouterr().err
    short = tmp_path / "short.yaml"
    short.write_text(Path(PAPER).read_text().replace("arrival_time: 40.0", "arrival_time: 5.0"))
    assert main(["plan", str(short), "-o", str(tmp_path / "p.json")]) == 2
    assert "arrival_time 5 s is too short" in capsys.readouterr().err
    junk = tmp_path / "junk.json"
    junk.write_text("{nope")
    assert main(["check", str(junk)]) == 2
    assert "not valid JSON at line 1" in capsys.readouterr().err
    nan = tmp_path / "nan.json"
    nan.write_text(planned.read_text().replace('"seed": 1,', '"seed": NaN,', 1))
    assert main(["check", str(nan)]) == 2
    assert "NaN is not a JSON number" in capsys.readouterr().err
    assert not (tmp_path / "p.json").exists()
    with pytest.raises(SystemExit) as exc:
        main(["plan", PAPER, "-o", str(tmp_path / "p.json"), "--strategy", "nope"])
    assert exc.value.code == 2


def test_console_script_prints_no_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\narrival_time: [\n")
    proc = subprocess.run(
        [sys.executable, "-m", "gcs_tau", "plan", str(bad), "-o", str(tmp_path / "p.json")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "YAML syntax error at line" in proc.stderr and "Traceback" not in proc.stderr


def test_planner_options_override_only_what_is_given():
    p = argparse.ArgumentParser()
    add_planner_arguments(p)
    args = p.parse_args(["--strategy", "oaat", "--seed", "4", "--iterations", "9"])
    assert planner_overrides(args) == {"strategy": "oaat", "seed": 4, "particles": None, "iterations": 9}
    with pytest.raises(SystemExit):
        p.parse_args(["--particles", "1"])


def test_planner_edges_are_a_plan_or_exit_2_naming_the_field(tmp_path, capsys):
    text = Path(PAPER).read_text()
    huge = tmp_path / "huge.yaml"
    huge.write_text(text.replace("arrival_time: 40.0", "arrival_time: 1.0e+308"))
    assert main(["plan", str(huge), "-o", str(tmp_path / "p.json"), "-q"]) == 2
    assert "line 7: arrival_time: Input should be less than or equal to 1000000000 (got 1e+308)" in capsys.readouterr().err
    assert not (tmp_path / "p.json").exists()


def test_fly_shows_the_planning_progress_on_a_terminal(monkeypatch, capsys):
    """``fly MISSION.yaml`` plans with the same bar as ``plan`` when stderr is a terminal."""
    from gcs_tau.commands import fly

    p = argparse.ArgumentParser()
    add_planner_arguments(p)
    args = p.parse_args(["--iterations", "40"])
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    plan, _, verdict = fly.load_flyable(PAPER, args)
    assert verdict.ok and plan.solved
    err = capsys.readouterr().err
    assert "global 0/40 it" in err and "conflicts left" in err


def test_commands_import_only_what_they_use(tmp_path):
    """``--help`` builds no sub-command and imports no numerical module; ``plan`` loads neither
    the benchmark campaign nor scipy (about 1.5 s of imports between them)."""
    probe = (
        "import sys; from gcs_tau.cli import main\n"
        "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in ('scipy', 'scipy.optimize', 'gcs_tau.study.campaign', 'gcs_tau.planning.planner') "
        "if m in sys.modules))"
    )
    run = lambda *argv: subprocess.run(
        [sys.executable, "-c", probe, *argv], capture_output=True, text=True, timeout=120, check=True
    ).stdout.splitlines()[-1]
    assert run("--help") == "[]"
    assert run("plan", "--help") == "[]"
    loaded = run("plan", PAPER, "-o", str(tmp_path / "p.json"), "-q", "--iterations", "5")
    assert "gcs_tau.planning.planner" in loaded  # it did plan
    assert "gcs_tau.study.campaign" not in loaded and "scipy" not in loaded
