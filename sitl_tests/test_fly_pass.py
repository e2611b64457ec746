"""Flying through the via points (``via_mode: pass``) on the fleet, and a version-1 plan file flown as before.

The pass mission is ``missions/paper-5uav.yaml`` at 11 s, shorter than any plan that stops
at the slots allows (13.6 s bound): every vehicle must keep moving through its slot.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from flyhelp import PAPER5, ROOT, assert_log_complete, fly_cli, summary, target_args, true_positions

from gcs_tau.core.missionfile import load_mission
from gcs_tau.flight.log import read_csv_columns
from gcs_tau.planning.planfile import load_plan


def _pass_mission(tmp_path: Path) -> Path:
    text = PAPER5.read_text().replace("arrival_time: 40.0", "arrival_time: 11.0\nvia_mode: pass")
    path = tmp_path / "paper-5uav-pass.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("target", ["sim", "sitl"])
def test_pass_mode_plan_flies_through_the_slots(target, tmp_path):
    mission_path = _pass_mission(tmp_path)
    log = tmp_path / "log"
    # one PX4 vehicle: OFFBOARD takes the same summed velocity / acceleration feed-forward
    extra = ["--autopilot", "uav5=px4"] if target == "sim" else []
    assert fly_cli("fly", str(mission_path), *target_args(target), *extra, "--yes", "--log", str(log)) == 0
    s = summary(log)
    assert s["status"] == "completed"
    mission = load_mission(mission_path)
    plan = load_plan(log / "plan.json")
    assert {tr.via_mode for tr in plan.trajectories.values()} == {"pass"}
    for vid, v in s["vehicles"].items():
        assert v["position_error_at_arrival"] <= 0.5, vid
        assert v["peak_tracking_error"] <= s["tracking_limit"], vid
    assert s["min_separation"]["value"] >= mission.safe_distance
    assert_log_complete(log, list(mission.ids))
    for vs in mission.vehicles:
        (ps,) = plan.trajectories[vs.id].passes()
        # the setpoints carry the summed motion: at the pass the commanded speed is far from 0
        c = read_csv_columns(log / "setpoints" / f"{vs.id}.csv")
        t = np.asarray([float(x) for x in c["t"]])
        vel = np.stack([np.asarray([float(x) for x in c[k]]) for k in ("vx", "vy", "vz")], axis=-1)
        assert np.linalg.norm(vel[np.argmin(np.abs(t - ps.t))]) > 2.0, vs.id
        if target == "sim":
            # the vehicle itself (the simulator's true track) went through the slot within the
            # tolerance plus its tracking error
            o = mission.origin
            p = true_positions(log, vs.id, (o.lat, o.lon, o.alt))
            closest = float(np.min(np.linalg.norm(p - np.asarray(vs.via[0]), axis=1)))
            assert closest <= mission.via_tolerance + s["vehicles"][vs.id]["peak_tracking_error"], vs.id


def test_a_version_1_plan_file_flies_unchanged(tmp_path):
    """A plan written before plan version 2 existed (tests/data, made by gcs-tau before via_mode)."""
    v1 = ROOT / "tests" / "data" / "plan-v1-paper-5uav.json"
    log = tmp_path / "log"
    assert fly_cli("fly", str(v1), *target_args("sim"), "--yes", "--log", str(log)) == 0
    s = summary(log)
    assert s["status"] == "completed"
    assert (log / "plan.json").read_bytes() == v1.read_bytes()  # the logged plan is the file flown, as it was
    for vid, v in s["vehicles"].items():
        assert v["position_error_at_arrival"] <= 0.5, vid
