"""``gcs-tau report``: a flight log's summary as a table, and rebuilt for a flight that never finished its log."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcs_tau.cli import main
from gcs_tau.core.missionfile import load_mission
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight.log import FlightLog
from gcs_tau.planning.planfile import Plan, save_plan


def test_report_prints_a_flight_and_rebuilds_an_unfinished_one(tmp_path, capsys):
    f = tmp_path / "m.yaml"
    f.write_text("name: r\norigin: {lat: 47.0, lon: 8.0, alt: 400.0}\narrival_time: 10.0\nlimits: {vmax: 5.0, amax: 3.0}\n"
                 "paz: {diameter: 3.0, height: 3.0}\nsafe_distance: 1.0\nvehicles:\n"
                 "  - {id: a, start: [0, 0, 5], goal: [10, 0, 5]}\n  - {id: b, start: [0, 10, 5], goal: [10, 10, 5]}\n")
    mission = load_mission(f)
    trajs = {"a": Trajectory((Segment.straight("tau-h", 0.0, 10.0, (0, 0, 5), (10, 0, 5), 0.5),)),
             "b": Trajectory((Segment.straight("tau-h", 0.0, 10.0, (0, 10, 5), (10, 10, 5), 0.5),))}
    log_dir = tmp_path / "log"
    with FlightLog(log_dir, ["a", "b"]) as log:
        save_plan(Plan(mission, "tau-h", 0, True, "global", trajs), log_dir / "plan.json")
        for t in np.arange(0.0, 12.0, 0.1):
            for vid, tr in trajs.items():
                p = tr.state(np.array([t]))[0][0]
                log.track(vid, (float(t), *p, 0.0, 0.0, 0.0, "GUIDED", 1))
        log.write_summary({"status": "running", "mission": "r", "vehicles": {}})
    assert main(["report", str(log_dir)]) == 0
    out = capsys.readouterr().out
    assert "INCOMPLETE" in out and "never finished" in out
    assert "flown minimum separation: 10.00 m" in out and out.count("0.00 m") >= 2
    assert main(["report", str(log_dir), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["vehicles"]["a"]["position_error_at_arrival"] == pytest.approx(0.0, abs=1e-6)
    assert main(["report", str(tmp_path)]) == 2


def test_report_says_how_long_each_vehicle_climbed_and_how_still_it_held_before_the_start(tmp_path, capsys):
    f = tmp_path / "m.yaml"
    f.write_text("name: r\norigin: {lat: 47.0, lon: 8.0, alt: 400.0}\narrival_time: 10.0\nlimits: {vmax: 5.0, amax: 3.0}\n"
                 "paz: {diameter: 3.0, height: 3.0}\nsafe_distance: 1.0\nvehicles:\n  - {id: a, start: [0, 0, 5], goal: [10, 0, 5]}\n")
    traj = Trajectory((Segment.straight("tau-h", 0.0, 10.0, (0, 0, 5), (10, 0, 5), 0.5),))
    log_dir = tmp_path / "log"
    with FlightLog(log_dir, ["a"]) as log:
        save_plan(Plan(load_mission(f), "tau-h", 0, True, "global", {"a": traj}), log_dir / "plan.json")
        log.event("takeoff")
        log.event("holding start", "a")
        for t in np.arange(-3.0, 0.0, 0.1):  # held 0.2 m east of its start
            log.track("a", (float(t), 0.2, 0.0, 5.0, 0.0, 0.0, 0.0, "GUIDED", 1))
        log.write_summary({"status": "aborted", "mission": "r", "vehicles": {}, "options": {"start_delay": 3.0}})
    assert main(["report", str(log_dir)]) == 0
    out = capsys.readouterr().out
    assert "before the start: a climb 0.0 s, hold 0.20 m RMS" in out
    assert main(["report", str(log_dir), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["start"]["a"]["hold_rms_m"] == pytest.approx(0.2)
