"""Replay: a saved plan (or a flight log) flies again the same way; an edited plan is refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from flyhelp import assert_log_complete, fly_cli, plan_copy, summary, target_args

from gcs_tau.flight.log import read_csv_columns, read_events


def commanded(log, vid):
    c = read_csv_columns(log / "setpoints" / f"{vid}.csv")
    rows = [i for i, t in enumerate(c["t"]) if float(t) >= 0.0]
    return {round(float(c["t"][i]), 6): tuple(float(c[k][i]) for k in ("x", "y", "z", "vx", "vy", "vz")) for i in rows}


@pytest.mark.parametrize("target", ["sim", "sitl"])
def test_replay_reproduces_the_flight(target, tmp_path):
    plan = plan_copy(tmp_path)
    first, second = tmp_path / "first", tmp_path / "second"
    assert fly_cli("fly", str(plan), *target_args(target), "--yes", "--log", str(first)) == 0
    assert fly_cli("replay", str(first), *target_args(target), "--yes", "--log", str(second)) == 0
    a, b = summary(first), summary(second)
    assert b["status"] == "completed" and b["command"] == "replay"
    assert (first / "plan.json").read_bytes() == (second / "plan.json").read_bytes() == plan.read_bytes()
    assert a["options"] == b["options"]
    for vid in a["vehicles"]:
        va, vb = a["vehicles"][vid], b["vehicles"][vid]
        assert vb["position_error_at_arrival"] <= 0.5
        assert abs(va["arrival_time_error"] - vb["arrival_time_error"]) < 0.2
        # the same tracking: within the limit both flew with (the peak is one sample's timing
        # jitter, x speedup on a loaded machine: not a property of the plan), and the same RMS
        assert va["peak_tracking_error"] <= a["tracking_limit"] and vb["peak_tracking_error"] <= b["tracking_limit"]
        assert abs(va["rms_tracking_error"] - vb["rms_tracking_error"]) < 0.1
        # the same setpoints at the same mission times
        ca, cb = commanded(first, vid), commanded(second, vid)
        common = sorted(set(ca) & set(cb))
        # up to the arrival time every tick is in both, but for those a starved ground station skipped
        # (counted in the summaries; after it each flight streams the goal until its own end)
        skipped = a["setpoint_timing"]["skipped_ticks"] + b["setpoint_timing"]["skipped_ticks"]
        upto = {t for t in set(ca) | set(cb) if t <= float(a["arrival_time"])}
        assert len(upto & set(common)) >= len(upto) - skipped
        assert np.allclose([ca[t] for t in common], [cb[t] for t in common], atol=1e-5)
    assert abs(a["min_separation"]["value"] - b["min_separation"]["value"]) < 0.2
    assert_log_complete(second, list(b["vehicles"]))


def test_an_edited_plan_is_refused(tmp_path, capsys):
    plan = plan_copy(tmp_path)
    data = json.loads(plan.read_text())
    data["vehicles"][0]["segments"][0]["goal"][0] += 0.5
    plan.write_text(json.dumps(data))
    log = tmp_path / "log"
    assert fly_cli("replay", str(plan), "--sim", "--yes", "--log", str(log)) == 1
    err = capsys.readouterr().err
    assert "refused" in err and "edited after planning" in err
    # nothing connected, nothing flew, and the log folder says so (every flight leaves one)
    s = summary(log)
    assert s["status"] == "refused" and "edited after planning" in s["reason"] and s["vehicles"] == {}
    assert [e["event"] for e in read_events(log)] == ["start", "refused", "log closed"]
    assert not list(log.glob("*.tlog")) and not (log / "plan.json").exists()
    assert fly_cli("fly", str(plan), "--sim", "--yes", "--log", str(tmp_path / "log2")) == 1
    assert summary(tmp_path / "log2")["status"] == "refused"
    assert fly_cli("fly", str(plan), "--sim", "--yes", "--log", str(log)) == 2  # a log folder is never overwritten


def test_an_edited_mission_inside_the_plan_is_refused(tmp_path, capsys):
    plan = plan_copy(tmp_path)
    data = json.loads(plan.read_text())
    data["mission"]["safe_distance"] = 0.1
    plan.write_text(json.dumps(data))
    assert fly_cli("replay", str(plan), "--sim", "--yes", "--log", str(tmp_path / "log")) == 1
    assert "mission was edited" in capsys.readouterr().err


def test_dry_run_prints_the_timeline_and_sends_nothing(tmp_path, capsys):
    plan = plan_copy(tmp_path)
    assert fly_cli("replay", str(plan), "--dry-run") == 0
    out = capsys.readouterr().out
    for vid in ("uav1", "uav2", "uav3", "uav4", "uav5"):
        assert f"{vid}:" in out
    assert out.count("takeoff") == 5 and out.count("pre-position") == 5 and out.count("arrival at the goal") == 5
    assert out.count("via point") >= 5 and "nothing was sent" in out
