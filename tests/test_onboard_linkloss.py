"""The player's link-loss policy (issue 30 item 4): the start file's ``link_loss continue|hold|land
<ms>`` line, and what the player does once no GCS was seen (``gcs:last_seen()``) for that long, in
real Lua 5.3 and 5.4 (lupa) with fake bindings; the simulated ArduPilot does the same."""

from __future__ import annotations

import numpy as np
import pytest
from test_onboard import RUNTIMES, Vehicle, frame, python_ned

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight.onboard_upload import start_text
from gcs_tau.onboard.legs import legs_text

PLAN = Trajectory((Segment("tau-h", 0.0, 10.0, (0, 0, 3), (8, 4, 5), (0.6, 0.7, 0.8)),), "stop")
SEEN = """
local F, seen = ...
F.seen = seen
F.env.gcs.last_seen = function(self) return { toint = function(_) return F.seen end } end
F.env.vehicle.set_mode = function(self, m) F.set_mode = m; F.mode = m; return true end
"""


def _flying(lua, policy: str | None):
    vf = frame()
    text = legs_text("uav1", PLAN, vf)
    h = text.split()[-1]
    car = Vehicle(lua)
    car.rt.execute(SEEN, car.F, 0)
    car.F.files["scripts/tau_legs.txt"] = text
    car.F.files["scripts/tau_start.txt"] = start_text(h, 5000, policy, 2000)
    car.F.seen = 4000
    return car, vf


def _hear_until(car, ms):
    while car.F.clock < ms:
        car.F.seen = car.F.clock
        if car.run_until(car.F.clock + 100) is None:
            return


def test_the_start_file_link_loss_line_is_checked():
    assert start_text("0123abcd", 5000) == "gcs-tau-start 1\nhash 0123abcd\nstart_ms 5000\n"
    assert start_text("0123abcd", 5000, "hold", 3000).endswith("start_ms 5000\nlink_loss hold 3000\n")
    with pytest.raises(ValueError, match="link_loss"):
        start_text("0123abcd", 5000, "drift", 3000)


@RUNTIMES
def test_continue_flies_the_plan_to_its_end_without_a_gcs(lua):
    car, vf = _flying(lua, "continue")
    _hear_until(car, 8000)
    assert car.run_until(5000 + 13_000) is None  # silent from 8 s on: the plan flown to its end
    rows = car.calls()
    assert rows[-1, 0] >= 5000 + 10_000
    assert np.abs(rows[:, 1:] - python_ned(PLAN, vf, (rows[:, 0] - 5000) / 1000.0)).max() <= 1e-6
    texts = car.texts()
    assert any(t.startswith("tau: no GCS for") and t.endswith("flying the plan on (link_loss continue)") for t in texts)
    assert any(t.startswith("tau: done") for t in texts)


@RUNTIMES
def test_hold_stops_at_the_plan_position_at_rest(lua):
    car, vf = _flying(lua, "hold")
    _hear_until(car, 8000)
    assert car.run_until(12_000) is None  # ended after the hold target
    rows = car.calls()
    last = rows[-1]
    seen = int(car.F.seen)
    assert seen + 2000 < last[0] <= seen + 2000 + 40  # the first 50 Hz cycle past the link-loss time
    assert np.allclose(last[1:4], python_ned(PLAN, vf, np.array([(last[0] - 5000) / 1000.0]))[0, :3], atol=1e-6)
    assert np.all(last[4:] == 0.0)
    assert any(t.endswith("holding (link_loss hold)") for t in car.texts())


@RUNTIMES
def test_land_switches_to_land(lua):
    car, _ = _flying(lua, "land")
    _hear_until(car, 8000)
    assert car.run_until(12_000) is None
    assert car.F.set_mode == 9 and any(t.endswith("landing (link_loss land)") for t in car.texts())


@RUNTIMES
def test_a_gcs_heard_again_is_said_and_the_plan_goes_on(lua):
    car, _ = _flying(lua, "continue")
    _hear_until(car, 7000)
    car.run_until(10_000)
    _hear_until(car, 11_000)
    assert "tau: GCS seen again" in car.texts()
    assert car.F.glue.state == "play"
