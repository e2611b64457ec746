"""Setpoint streams: per-vehicle frames and sampling."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.core import geo
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight import setpoints as sp

ORIGIN = (47.397742, 8.545594, 488.0)


def _traj() -> Trajectory:
    return Trajectory((Segment.straight("tau-h", 2.0, 10.0, (0.0, 0.0, 5.0), (30.0, 30.0, 10.0), 0.4),))


def test_same_origin_enu_mission_is_an_axis_swap():
    vf = sp.VehicleFrame.build("enu", ORIGIN, ORIGIN)
    p = np.array([[1.0, 2.0, 3.0], [-4.0, 5.0, 0.5]])
    np.testing.assert_allclose(vf.to_local_ned(p), [[2.0, 1.0, -3.0], [5.0, -4.0, -0.5]], atol=1e-9)
    np.testing.assert_allclose(vf.vec_to_local_ned(p), [[2.0, 1.0, -3.0], [5.0, -4.0, -0.5]], atol=1e-12)
    ned_mission = sp.VehicleFrame.build("ned", ORIGIN, ORIGIN)
    np.testing.assert_allclose(ned_mission.to_local_ned(p), p, atol=1e-9)


def test_offset_ekf_origin_maps_to_the_same_place_on_earth():
    ekf = geo.local_to_geodetic([12.0, -7.0, 1.5], ORIGIN, "enu")  # vehicle's EKF origin, 1.5 m higher
    vf = sp.VehicleFrame.build("enu", ORIGIN, tuple(float(x) for x in ekf))
    p = np.array([[20.0, 25.0, 10.0], [12.0, -7.0, 1.5]])
    ned = vf.to_local_ned(p)
    np.testing.assert_allclose(ned[1], [0.0, 0.0, 0.0], atol=1e-6)  # the EKF origin itself
    np.testing.assert_allclose(ned[0], [32.0, 8.0, -8.5], atol=1e-3)  # ~ offsets in N, E, -U
    # exact: the NED point seen from the EKF origin is the mission point on the globe
    lat, lon, alt = geo.local_to_geodetic(ned, vf.ekf_origin, "ned")
    mlat, mlon, malt = vf.to_global(p)
    np.testing.assert_allclose(lat, mlat, atol=1e-10)
    np.testing.assert_allclose(lon, mlon, atol=1e-10)
    np.testing.assert_allclose(alt, malt, atol=1e-6)
    np.testing.assert_allclose(vf.from_local_ned(ned), p, atol=1e-9)
    np.testing.assert_allclose(vf.from_global(lat, lon, alt), p, atol=1e-6)
    v = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(vf.vec_from_local_ned(vf.vec_to_local_ned(v)), v, atol=1e-12)


def test_frame_rejects_bad_input():
    with pytest.raises(ValueError, match="mission frame"):
        sp.VehicleFrame.build("xyz", ORIGIN, ORIGIN)
    with pytest.raises(ValueError, match="EKF origin"):
        sp.VehicleFrame.build("enu", ORIGIN, (95.0, 0.0, 0.0))


def test_sample_at_rate_covers_the_window_and_matches_the_trajectory():
    tr = _traj()
    s = sp.sample(tr, rate=20.0, t0=0.0, t1=13.0)
    assert s.t[0] == 0.0 and s.t[-1] == pytest.approx(13.0)
    np.testing.assert_allclose(np.diff(s.t), 0.05, atol=1e-9)
    p, v, a = tr.state(s.t)
    np.testing.assert_allclose(s.pos, p)
    np.testing.assert_allclose(s.vel, v)
    np.testing.assert_allclose(s.acc, a)
    np.testing.assert_allclose(s.pos[s.t < 2.0], [[0.0, 0.0, 5.0]] * int(np.sum(s.t < 2.0)))  # delayed start holds
    np.testing.assert_allclose(s.pos[-1], [30.0, 30.0, 10.0], atol=1e-9)
    np.testing.assert_allclose(s.vel[-1], 0.0, atol=1e-9)
    with pytest.raises(ValueError, match="1-50 Hz"):
        sp.sample(tr, rate=60.0)
    mt = sp.sample(tr, times=[0.0, 3.5, 7.0])
    np.testing.assert_allclose(mt.pos, tr.state([0.0, 3.5, 7.0])[0])


def test_track_yaw_points_along_the_motion_and_holds_when_slow():
    s = sp.sample(_traj(), rate=10.0, t0=0.0, t1=14.0, yaw="track")
    np.testing.assert_allclose(s.yaw, np.pi / 4, atol=1e-9)  # north-east in ENU, before, during and after
    s_ned = sp.sample(_traj(), rate=10.0, t0=0.0, t1=14.0, yaw="track", frame="ned")
    np.testing.assert_allclose(s_ned.yaw, np.pi / 4, atol=1e-9)
    back = Trajectory((Segment.straight("tau-h", 0.0, 10.0, (0.0, 0.0, 5.0), (0.0, -20.0, 5.0), 0.4),))
    assert np.allclose(sp.sample(back, rate=5.0, yaw="track").yaw, np.pi)  # due south
    fixed = sp.sample(back, rate=5.0, yaw=np.radians(90.0))
    np.testing.assert_allclose(fixed.yaw, np.pi / 2)


def test_to_vehicle_applies_the_per_vehicle_offset():
    ekf = tuple(float(x) for x in geo.local_to_geodetic([5.0, 5.0, 0.0], ORIGIN, "enu"))
    vs = sp.to_vehicle(sp.sample(_traj(), rate=5.0), sp.VehicleFrame.build("enu", ORIGIN, ekf))
    np.testing.assert_allclose(vs.ned[-1], [25.0, 25.0, -10.0], atol=1e-3)
    np.testing.assert_allclose(vs.alt[-1], 498.0, atol=1e-3)
    assert len(vs) == len(vs.lat) == len(vs.yaw)
