"""Every bad input of issue 11, as a user types it: a clear error (exit 2, naming the file or
option), or a refusal (exit 1) with its log; never a traceback, a hang or a silent accept.

The random counterpart is ``test_fuzz_inputs.py``; this file holds each reported case.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from planhelp import parallel_plan

from gcs_tau.cli import main
from gcs_tau.core.fileio import atomic_write_text, check_name, safe_file_name
from gcs_tau.core.limits import MAX_INT_DIGITS, MAX_NESTING
from gcs_tau.flight.log import default_log_dir
from gcs_tau.planning.planfile import plan_text, plan_to_dict, save_plan, sha256_of

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "missions" / "paper-5uav.yaml")


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    """Exit code and stderr of ``gcs-tau ARGS`` (argparse errors exit 2 through SystemExit)."""
    try:
        code = main(list(args))
    except SystemExit as done:
        code = int(done.code or 0)
    return code, capsys.readouterr().err


def error_line(err: str) -> str:
    """The one line of an error: ``gcs-tau CMD: error: ...`` (or argparse's), bounded."""
    lines = [x for x in err.splitlines() if "error:" in x]
    assert lines and len(err) < 5000, err[:500]
    return lines[0]


@pytest.fixture
def plan_file(tmp_path: Path) -> Path:
    p = tmp_path / "plan.json"
    save_plan(parallel_plan(), p)
    return p


def rehashed(doc: dict) -> str:
    """A plan document edited and given fresh hashes (an edit the hashes do not show)."""
    doc["mission_sha256"] = sha256_of(doc["mission"])
    doc.pop("plan_sha256", None)
    doc["plan_sha256"] = sha256_of(doc)
    return json.dumps(doc)


def plan_commands(p: Path, tmp: Path) -> list[list[str]]:
    """Every command that reads a plan file."""
    return [["check", str(p)], ["replay", str(p), "--dry-run"], ["export", str(p), "-o", str(tmp / "csv")],
            ["plot", str(p), "-o", str(tmp / "p.png")], ["sim", "--plan", str(p), "--duration", "0.05"],
            ["fly", str(p), "--sim", "--yes", "--log", str(tmp / "log")]]


# --------------------------------------------------------------------------- 1-3: plan files


@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity", "1e400"])
def test_non_finite_numbers_in_a_plan_are_an_input_error_for_every_command(plan_file, tmp_path, capsys, bad):
    plan_file.write_text(plan_file.read_text().replace('"arrival_time": 40.0', f'"arrival_time": {bad}', 1))
    for args in plan_commands(plan_file, tmp_path):
        code, err = run(capsys, *args)
        assert code == 2, args
        assert str(plan_file) in error_line(err) and "not valid JSON" in err, args
    assert not (tmp_path / "log").exists() and not (tmp_path / "csv").exists()


@pytest.mark.parametrize("text,why", [
    ("[" + "1" * 5000 + "]", f"an integer of 5000 digits (at most {MAX_INT_DIGITS})"),
    ("[" * 10000 + "]" * 10000, f"nested 10000 deep; at most {MAX_NESTING} levels"),
    ('{"a": "\\u00e9", "b": [' + ",".join(["1"] * 10) + "]}" * 1, "format: required field is missing"),
])
def test_hostile_json_plans_are_input_errors(tmp_path, capsys, text, why):
    p = tmp_path / "p.json"
    p.write_text(text)
    for args in plan_commands(p, tmp_path):
        code, err = run(capsys, *args)
        assert code == 2 and why in error_line(err), args


def test_non_utf8_files_are_input_errors(tmp_path, capsys):
    bad = tmp_path / "p.json"
    bad.write_bytes(b"\xff")
    code, err = run(capsys, "replay", str(bad), "--dry-run")
    assert code == 2 and "not UTF-8 text: byte 0xff at line 1, column 1" in error_line(err)
    mission = tmp_path / "m.yaml"
    mission.write_bytes(b"name: x\n\xfe\n")
    code, err = run(capsys, "plan", str(mission), "-o", str(tmp_path / "o.json"))
    assert code == 2 and "byte 0xfe at line 2, column 1" in error_line(err)
    fleet = tmp_path / "fleet.yaml"
    fleet.write_bytes(b"vehicles:\n  uav1: \xff\n")
    code, err = run(capsys, "fly", PAPER, "--fleet", str(fleet), "--yes")
    assert code == 2 and "fleet.yaml: not UTF-8 text" in error_line(err)


def test_a_hostile_yaml_mission_or_fleet_is_an_input_error(tmp_path, capsys):
    for body, why in (("name: x\narrival_time: " + "9" * 5000 + "\n", "an integer of 5000 digits"),
                      ("name: " + "[" * 5000 + "]" * 5000 + "\n", "nested more than"),
                      ("&a [*a]\n", "recursive alias")):
        m = tmp_path / "m.yaml"
        m.write_text(body)
        code, err = run(capsys, "plan", str(m), "-o", str(tmp_path / "o.json"))
        assert code == 2 and why in error_line(err), body[:40]
        fleet = tmp_path / "f.yaml"
        fleet.write_text(body)
        code, err = run(capsys, "fly", PAPER, "--fleet", str(fleet), "--yes")
        assert code == 2 and why in error_line(err), body[:40]


# --------------------------------------------------------------------------- 4: output paths, checked before the work


def test_output_paths_are_checked_before_planning(tmp_path, capsys):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    cases = [(tmp_path / "adir", "is a folder; give a file name"), (tmp_path / "afile" / "p.json", "is a file, not a folder"),
             ("/proc/x.json", "cannot write in /proc"), ("", "an empty path"), (tmp_path / ("p" * 300 + ".json"), "longer than 255 bytes")]
    for out, why in cases:
        code, err = run(capsys, "plan", PAPER, "-o", str(out))
        assert code == 2 and why in error_line(err), out
        assert "global" not in err  # the planner's progress never started
    code, err = run(capsys, "export", str(tmp_path / "nope.json"), "-o", str(tmp_path / "afile" / "sub"))
    assert code == 2 and "is a file, not a folder" in error_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile"]


# --------------------------------------------------------------------------- 5: report trusts no summary.json


@pytest.mark.parametrize("summary,field", [
    ([1, 2, 3], "a flight summary is a JSON object, got list"),
    ({"status": 5}, "status: Input should be a valid string (got 5)"),
    ({"vehicles": "ab"}, "vehicles: Input should be a valid dictionary (got 'ab')"),
    ({"min_separation": {"value": 1}}, "min_separation.t: Field required"),
    ({"vehicles": {"a": {"peak_tracking_error": "far"}}}, "vehicles.a.peak_tracking_error"),
    ({"failed_checks": [{"vehicle": 1}]}, "failed_checks[0].vehicle"),
])
def test_report_refuses_a_malformed_summary_naming_the_field(tmp_path, capsys, summary, field):
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    for extra in ([], ["--json"]):
        code, err = run(capsys, "report", str(tmp_path), *extra)
        assert code == 2 and field in error_line(err)


# --------------------------------------------------------------------------- 6: an empty plan


def test_a_plan_without_vehicles_is_an_input_error(plan_file, tmp_path, capsys):
    doc = json.loads(plan_file.read_text())
    doc["vehicles"] = []
    plan_file.write_text(rehashed(doc))
    for args in plan_commands(plan_file, tmp_path):
        code, err = run(capsys, *args)
        assert code == 2 and "vehicles: a plan needs at least one vehicle" in error_line(err), args


# --------------------------------------------------------------------------- 8: echoes are bounded, sizes limited


def test_an_anchor_bomb_in_a_wrong_typed_field_is_refused_at_once(tmp_path, capsys):
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for k, name in enumerate("bcdefghi"):
        prev = "abcdefghi"[k]
        lines.append(f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]")
    m = tmp_path / "m.yaml"
    m.write_text("\n".join(lines) + "\nname: *i\n")
    assert m.stat().st_size < 1000
    code, err = run(capsys, "plan", str(m), "-o", str(tmp_path / "o.json"))
    assert code == 2 and "once its aliases (*name) are expanded" in error_line(err)


def test_huge_values_are_quoted_in_part(tmp_path, capsys, mission_data):
    import yaml

    data = mission_data(name="n" * 200_000)
    data["vehicles"][0]["start"] = [0.0] * 20_000
    m = tmp_path / "m.yaml"
    m.write_text(yaml.safe_dump(data))
    code, err = run(capsys, "plan", str(m), "-o", str(tmp_path / "o.json"))
    assert code == 2 and len(err) < 2000 and "name:" in err and "vehicles[0].start" in err
    m.write_text("name: " + "x" * (3 * 1024 * 1024))
    code, err = run(capsys, "plan", str(m), "-o", str(tmp_path / "o.json"))
    assert code == 2 and "a mission file holds at most 2097152 bytes" in error_line(err)


def test_too_many_vehicles_or_via_points_are_refused(tmp_path, capsys, mission_data):
    import yaml

    data = mission_data()
    data["vehicles"] = [{"id": f"v{i}", "start": [i, 0.0, 5.0], "goal": [i, 9.0, 5.0]} for i in range(1001)]
    m = tmp_path / "m.yaml"
    m.write_text(yaml.safe_dump(data))
    code, err = run(capsys, "plan", str(m), "-o", str(tmp_path / "o.json"))
    assert code == 2 and "vehicles: expected at most 1000 item(s), got 1001" in err
    data = mission_data()
    data["vehicles"][0]["via"] = [[1.0, 1.0, 5.0]] * 101
    m.write_text(yaml.safe_dump(data))
    code, err = run(capsys, "plan", str(m), "-o", str(tmp_path / "o.json"))
    assert code == 2 and "vehicles[0].via: expected at most 100 item(s), got 101" in err


# --------------------------------------------------------------------------- 9: options


@pytest.mark.parametrize("args,why", [
    (["sim", "--vehicles", "1", "--duration", "nan"], "--duration: expected a finite number > 0, got 'nan'"),
    (["sim", "--vehicles", "1", "--latency", "inf"], "--latency: expected a finite number"),
    (["sim", "--vehicles", "1", "--speedup", "inf"], "--speedup: expected a finite number"),
    (["sim", "--vehicles", "1", "--drop-link", "uav1=nan"], "--drop-link: expected ID=SECONDS"),
    (["sim", "--vehicles", "1", "--base-port", "70000"], "--base-port: expected an integer >= 0 <= 65535"),
    (["sim", "--vehicles", "1", "--seed", "-1"], "--seed: expected an integer >= 0"),
    (["sim", "--vehicles", "1", "--signing-key", ""], "empty passphrase"),
    (["fly", PAPER, "--sim", "--yes", "--yaw", "nan"], "--yaw: expected hold, track or a heading in degrees, got 'nan'"),
    (["fly", PAPER, "--sim", "--yes", "--yaw", "inf"], "--yaw: expected hold, track or a heading in degrees"),
    (["fly", PAPER, "--sim", "--yes", "--link-timeout", "inf"], "--link-timeout: expected a finite number"),
    (["fly", PAPER, "--sim", "--yes", "--sim-loss", "1.5"], "--sim-loss: expected a finite number >= 0 and < 1"),
    (["fly", PAPER, "--connect", "uav1=udpin:0.0.0.0:14550", "--sim-latency", "30", "--yes"], "--sim-latency: only with --sim"),
    (["fly", PAPER, "--sim", "--yes", "--signing-key", ""], "--signing-key: empty passphrase"),
    (["fly", PAPER, "--sim", "--yes", "--signing-key", "1234567"], "--signing-key: a passphrase of 7 characters is too weak"),
    (["fly", PAPER, "--sim", "--yes", "--autopilot", "bogus"], "--autopilot 'bogus': expected ardupilot or px4"),
    (["plan", PAPER, "-o", "x.json", "--iterations", "1" + "0" * 40], "--iterations: expected an integer"),
    (["bench", "paper", "--spacing", "inf"], "--spacing: expected a finite number >= 0.1"),
])
def test_bad_options_are_refused_before_any_work(tmp_path, capsys, monkeypatch, args, why):
    monkeypatch.chdir(tmp_path)
    code, err = run(capsys, *args)
    assert code == 2 and why in error_line(err)
    assert list(tmp_path.iterdir()) == []


def test_replay_dry_run_and_export_check_their_options(plan_file, tmp_path, capsys):
    for args, why in ((["replay", str(plan_file), "--dry-run", "--autopilot", "bogus"], "--autopilot 'bogus'"),
                      (["replay", str(plan_file), "--dry-run", "--yaw", "nan"], "--yaw"),
                      (["replay", str(plan_file), "--dry-run", "--autopilot", "uav9=px4"], "no vehicle 'uav9' in the plan"),
                      (["export", str(plan_file), "-o", str(tmp_path / "o"), "--yaw", "inf"], "--yaw")):
        code, err = run(capsys, *args)
        assert code == 2 and why in error_line(err), args


# --------------------------------------------------------------------------- 10: fleet files


def test_a_fleet_file_with_a_duplicate_vehicle_is_refused(tmp_path, capsys):
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text("vehicles:\n  uav1: udpin:0.0.0.0:14550\n  uav1: udpin:0.0.0.0:14560\n")
    code, err = run(capsys, "fly", PAPER, "--fleet", str(fleet), "--yes")
    assert code == 2 and "duplicate key 'uav1' (first at line 2)" in error_line(err)


# --------------------------------------------------------------------------- 11: a closed pipe


def test_report_json_into_a_closed_pipe_exits_quietly(tmp_path):
    log = tmp_path / "log"
    log.mkdir()
    (log / "summary.json").write_text(json.dumps({"status": "completed", "vehicles": {f"v{i}": {} for i in range(5000)}}))
    cmd = f"{sys.executable} -m gcs_tau report {log} --json | head -n 1"
    out = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.stdout == "{\n" and "Traceback" not in out.stderr and out.stderr == ""
    assert out.returncode == 141


# --------------------------------------------------------------------------- security


def test_ids_and_names_never_lead_outside_their_folder(plan_file, tmp_path, capsys):
    for name in ("../../../pwned", "..", ".", "a/b", "a\\b", "x\x00y", "n" * 300):
        with pytest.raises(Exception, match="vehicle id"):
            check_name(name, "vehicle id")
    assert safe_file_name("../../escape") == "_.._escape"
    assert default_log_dir(tmp_path / "flights", "../../escape").parent == tmp_path / "flights"
    # a plan whose mission is named to escape, edited (so refused): the refusal's log stays under flights/
    doc = json.loads(plan_file.read_text())
    doc["mission"]["name"] = "../../escape"
    plan_file.write_text(json.dumps(doc))
    os.chdir(tmp_path)
    try:
        code, err = run(capsys, "fly", str(plan_file), "--sim", "--yes")
    finally:
        os.chdir(ROOT)
    assert code == 1 and "edited after planning" in err
    (log,) = (tmp_path / "flights").iterdir()
    assert log.name.startswith("_.._escape-") and (log / "summary.json").exists()
    # ids of a plan become file names in sim --record too
    doc = plan_to_dict(parallel_plan())
    doc["vehicles"][0]["id"] = "../../pwned"
    plan_file.write_text(rehashed(doc))
    code, err = run(capsys, "sim", "--plan", str(plan_file), "--record", str(tmp_path / "rec"), "--duration", "0.05")
    assert code == 2 and "cannot be used as a file name" in error_line(err)
    assert not (tmp_path.parent / "pwned.csv").exists() and not (tmp_path / "rec").exists()


@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_honour_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "f.txt", "x")
        save_plan(parallel_plan(), tmp_path / "plan.json")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "f.txt").stat().st_mode) == mode
    assert stat.S_IMODE((tmp_path / "plan.json").stat().st_mode) == mode
    assert (tmp_path / "plan.json").read_text() == plan_text(parallel_plan())
