"""Quadrotor dynamics: hover, step response, limits, ground contact, feed-forward tracking."""

from __future__ import annotations

import numpy as np

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.sim.dynamics import DynamicsParams, FleetDynamics, G

DT = 0.01


def _flying(n: int = 1, **kw) -> FleetDynamics:
    d = FleetDynamics(n, DynamicsParams(**kw))
    d.motors[:] = True
    d.landed[:] = False
    d.p[:, 2] = -10.0
    d.thrust[:] = G
    for i in range(n):
        d.hold_here(i)
    return d


def test_hover_holds_position_and_attitude_level():
    d = _flying()
    for _ in range(500):
        d.step(DT)
    np.testing.assert_allclose(d.p[0], [0.0, 0.0, -10.0], atol=1e-6)
    assert abs(d.roll[0]) < 1e-9 and abs(d.pitch[0]) < 1e-9
    assert abs(d.thrust[0] - G) < 1e-6


def test_position_step_settles_with_bounded_overshoot_and_tilt():
    d = _flying()
    d.tgt_pos[0] = (10.0, 0.0, -10.0)
    north, tilt = [], []
    for _ in range(1500):
        d.step(DT)
        north.append(d.p[0, 0])
        tilt.append(np.hypot(d.roll[0], d.pitch[0]))
    assert abs(north[-1] - 10.0) < 0.05
    assert max(north) < 10.0 + 1.0  # overshoot under 10 %
    assert max(tilt) <= d.prm.tilt_max + 1e-6
    assert max(abs(np.array([d.pitch[0]]))) < 0.05  # level again once settled


def test_pitch_sign_follows_aerospace_convention():
    d = _flying()
    d.tgt_pos[0] = (10.0, 0.0, -10.0)  # accelerate north with yaw 0: nose down = negative pitch
    for _ in range(20):
        d.step(DT)
    assert d.pitch[0] < -0.05 and abs(d.roll[0]) < 1e-6
    d2 = _flying()
    d2.tgt_pos[0] = (0.0, 10.0, -10.0)  # accelerate east: roll right = positive roll
    for _ in range(20):
        d2.step(DT)
    assert d2.roll[0] > 0.05


def test_disarmed_vehicle_stays_on_the_ground_and_falls_in_the_air():
    d = FleetDynamics(2)
    d.p[1, 2] = -5.0
    d.landed[1] = False
    for _ in range(300):
        d.step(DT)
    np.testing.assert_allclose(d.p[0], 0.0)
    assert d.landed.all() and d.p[1, 2] == 0.0 and np.all(d.v == 0.0)


def test_takeoff_from_the_ground_when_commanded_up():
    d = FleetDynamics(1)
    d.motors[0] = True
    d.hold_here(0)
    d.tgt_pos[0, 2] = -5.0
    d.vmax_up[0] = 2.5
    vz = []
    for _ in range(600):
        d.step(DT)
        vz.append(d.v[0, 2])
    assert not d.landed[0]
    assert abs(d.p[0, 2] + 5.0) < 0.05
    assert min(vz) > -2.5 - 0.3  # climb speed limit respected (small overshoot of the velocity loop)


def test_feed_forward_tracking_of_a_tau_trajectory_is_tight():
    tr = Trajectory((Segment.straight("tau-h", 0.0, 20.0, (0.0, 0.0, 10.0), (40.0, 30.0, 15.0), 0.4),))
    d = _flying()
    errs = []
    t = 0.0
    # mission frame ENU -> NED axes of the vehicle (same origin)
    swap = lambda v: np.array([v[1], v[0], -v[2]])
    for _ in range(2200):
        p, v, a = tr.state([t])
        d.tgt_pos[0], d.tgt_vel[0], d.tgt_acc[0] = swap(p[0]), swap(v[0]), swap(a[0])
        d.step(DT)
        t += DT
        pe, _, _ = tr.state([t])
        errs.append(np.linalg.norm(d.p[0] - swap(pe[0])))
    assert max(errs) < 0.5
    assert errs[-1] < 0.05


def test_gusts_are_seeded_and_rejected_by_the_integrator():
    runs = []
    for _ in range(2):
        d = FleetDynamics(1, DynamicsParams(gust_sigma=1.0, mean_wind=(3.0, 0.0, 0.0)), rng=np.random.default_rng(7))
        d.motors[0] = True
        d.landed[0] = False
        d.p[0, 2] = -10.0
        d.thrust[0] = G
        d.hold_here(0)
        for _ in range(2000):
            d.step(DT)
        runs.append(d.p[0].copy())
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.linalg.norm(runs[0] - [0.0, 0.0, -10.0]) < 1.0
