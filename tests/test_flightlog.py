"""The flight log folder and the flight figures computed from it (:mod:`gcs_tau.flight.summary`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight.log import FlightLog, Track, read_events, read_summary, read_track
from gcs_tau.flight.summary import LAG_SPAN, compute_summary, min_separation, time_lag, vehicle_figures


def line(start, goal, t0=0.0, duration=10.0):
    return Trajectory((Segment.straight("tau-h", t0, duration, start, goal, 0.5),))


def flown(traj, lag=0.0, t0=-2.0, t1=12.0, rate=10.0, offset=(0.0, 0.0, 0.0)):
    t = np.arange(t0, t1, 1.0 / rate)
    p, v, _ = traj.state(t - lag)
    return Track(t, p + np.asarray(offset), v)


def test_log_folder_layout_and_round_trip(tmp_path):
    with FlightLog(tmp_path / "log", ["uav1", "uav2"]) as log:
        log.event("connect", "uav1", connection="udpin:0.0.0.0:1")
        log.track("uav1", (0.5, 1.0, 2.0, 3.0, 0.1, 0.2, 0.3, "GUIDED", 1))
        log.track("uav1", (0.6, 1.5, 2.5, 3.5, 0.1, 0.2, 0.3, "GUIDED", 1))
        log.setpoint("uav2", (0, 0.0, 0.001, 0.2, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0.0, 2, 1, -3))
        log.write_summary({"status": "completed", "value": np.float64(1.5)})
    root = tmp_path / "log"
    assert read_summary(root) == {"status": "completed", "value": 1.5}
    ev = read_events(root)
    assert ev[0]["event"] == "connect" and ev[0]["vehicle"] == "uav1" and ev[0]["connection"] == "udpin:0.0.0.0:1"
    tr = read_track(root / "track" / "uav1.csv")
    assert np.allclose(tr.t, [0.5, 0.6]) and np.allclose(tr.pos[1], [1.5, 2.5, 3.5]) and tr.mode == ("GUIDED", "GUIDED") and tr.armed.all()
    assert (root / "setpoints" / "uav2.csv").read_text().splitlines()[0].startswith("tick,t,sent,late_ms,x,y,z")
    assert not list(root.glob("**/*.tmp"))


def test_a_torn_last_line_is_skipped(tmp_path):
    with FlightLog(tmp_path, ["a"]) as log:
        log.track("a", (0.0, 1, 1, 1, 0, 0, 0, "GUIDED", 1))
    with open(tmp_path / "track" / "a.csv", "a") as fh:
        fh.write("0.1,1,1")
    with open(tmp_path / "events.jsonl", "a") as fh:
        fh.write('{"t": 1, "ev')
    assert len(read_track(tmp_path / "track" / "a.csv").t) == 1
    assert read_events(tmp_path) == []


def test_the_arrival_time_error_is_how_late_the_plan_was_flown_not_when_the_goal_was_first_near():
    traj = line([0, 0, 5], [20, 0, 5])
    assert time_lag(flown(traj, lag=0.37), traj, 10.0) == pytest.approx(0.37, abs=1e-9)  # to the 0.01 s step, off the coarse grid
    assert time_lag(flown(traj, lag=-1.23), traj, 10.0) == pytest.approx(-1.23, abs=1e-9)
    assert time_lag(flown(traj, lag=9.0), traj, 10.0) == LAG_SPAN  # later than the span: reported at its edge
    assert time_lag(flown(traj, t1=0.5), traj, 10.0) is None  # too few samples in the mission
    # on time, but its estimate wandering up to 0.5 m along the path (PX4 SIH with its defaults):
    # the tau-guided plan creeps the last metre, so the first time within 0.5 m of the goal moves
    # by seconds; the arrival time error (the whole flight's lag) does not
    track = flown(traj)
    track.pos[:, 0] -= 0.5 * np.sin(track.t / 5.0) ** 2
    plan_t, plan_p = np.linspace(0, 10, 10001), traj.state(np.linspace(0, 10, 10001))[0]
    plan_near = plan_t[np.argmax(np.linalg.norm(plan_p - traj.goal, axis=1) <= 0.5)]
    flown_near = track.t[np.argmax(np.linalg.norm(track.pos - traj.goal, axis=1) <= 0.5)]
    assert abs(flown_near - plan_near) > 1.0
    fig = vehicle_figures(track, traj, 10.0, 10.0)
    assert abs(fig["arrival_time_error"]) <= 0.1 and fig["position_error_at_arrival"] == pytest.approx(0.5 * np.sin(2.0) ** 2, abs=0.01)


def test_min_separation_finds_the_pair_and_time():
    t = np.linspace(0, 10, 1001)
    a = np.stack([t, np.zeros_like(t), np.zeros_like(t)], -1)
    b = np.stack([10 - t, np.full_like(t, 2.0), np.zeros_like(t)], -1)
    c = np.stack([t, np.full_like(t, 50.0), np.zeros_like(t)], -1)
    sep = min_separation(t, {"b": b, "a": a, "c": c})
    assert sep["pair"] == ["a", "b"] and sep["value"] == pytest.approx(2.0, abs=1e-6) and sep["t"] == pytest.approx(5.0, abs=0.01)
    assert min_separation(t, {"a": a}) is None


def test_a_lagging_vehicle_has_a_positive_arrival_error_and_tracking_error():
    traj = line([0, 0, 5], [20, 0, 5])
    exact = vehicle_figures(flown(traj), traj, 10.0, 10.0)
    assert exact["peak_tracking_error"] == pytest.approx(0.0, abs=1e-9)
    assert exact["arrival_time_error"] == pytest.approx(0.0, abs=0.02)
    assert exact["position_error_at_arrival"] == pytest.approx(0.0, abs=1e-6)
    late = vehicle_figures(flown(traj, lag=0.3), traj, 10.0, 10.0)
    assert late["arrival_time_error"] == pytest.approx(0.3, abs=1e-9)
    peak_speed = float(np.max(np.linalg.norm(traj.state(np.linspace(0, 10, 2001))[1], axis=1)))
    assert 0 < late["peak_tracking_error"] <= 0.3 * peak_speed + 1e-6
    off = vehicle_figures(flown(traj, offset=(0, 0.4, 0)), traj, 10.0, 10.0)
    assert off["peak_tracking_error"] == pytest.approx(0.4) and off["rms_tracking_error"] == pytest.approx(0.4)
    assert off["position_error_at_arrival"] == pytest.approx(0.4)


def test_figures_are_none_when_the_track_stops_before_arrival():
    traj = line([0, 0, 5], [20, 0, 5])
    fig = vehicle_figures(flown(traj, t1=4.0), traj, 10.0, 10.0)
    assert fig["position_error_at_arrival"] is None and fig["arrival_time_error"] is None
    assert fig["peak_tracking_error"] == pytest.approx(0.0, abs=1e-9)


def test_compute_summary_spread_and_separation():
    ta, tb = line([0, 0, 5], [20, 0, 5]), line([0, 3, 5], [20, 3, 5])
    tracks = {"a": flown(ta), "b": flown(tb, lag=0.2)}
    s = compute_summary(tracks, {"a": ta, "b": tb}, 10.0, 10.0)
    assert s["arrival_spread"] == pytest.approx(0.2, abs=1e-9)
    assert s["min_separation"]["pair"] == ["a", "b"] and 2.0 < s["min_separation"]["value"] <= 3.0 + 1e-9
    assert s["min_separation"]["unobserved_s"] == 0.0
    assert json.dumps(s)


def test_the_flown_separation_is_not_interpolated_across_a_link_cut():
    """b's telemetry is cut for 10 s while it crosses a's path: the summary does not draw the straight line between
    its last and first samples (which would pass 0.1 m from a), and says how long it could not see."""
    ta, tb = line([0, 0, 5], [20, 0, 5]), line([0, 4, 5], [20, 4, 5])
    a, b = flown(ta, t1=16.0), flown(tb, t1=16.0)
    t = b.t
    keep = (t < 2.0) | (t > 12.0)
    ghost = b.pos.copy()
    ghost[t > 12.0, 1] = -4.0  # after the cut b is on the other side of a's path
    cut = Track(t[keep], ghost[keep], b.vel[keep])
    s = compute_summary({"a": a, "b": cut}, {"a": ta, "b": tb}, 10.0, 10.0)
    assert s["min_separation"]["value"] >= 4.0 - 1e-9
    assert s["min_separation"]["unobserved_s"] == pytest.approx(10.2, abs=0.1)  # 1.9 s to 12.1 s
    from gcs_tau.commands.report import format_summary
    assert f"{s['min_separation']['unobserved_s']:.1f} s not seen (telemetry gaps)" in format_summary({**s, "vehicles": {}})


def test_min_separation_of_a_large_fleet_is_the_same_in_chunks(monkeypatch):
    rng = np.random.default_rng(3)
    t = np.linspace(0, 10, 300)
    pos = {f"v{k:03d}": rng.normal(scale=30.0, size=(len(t), 3)) for k in range(60)}
    whole = min_separation(t, pos)
    monkeypatch.setattr("gcs_tau.flight.summary.SEPARATION_CHUNK", 5000)
    assert min_separation(t, pos) == whole
