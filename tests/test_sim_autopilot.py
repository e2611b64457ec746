"""ArduPilot Copter and PX4 personalities: arming, modes, takeoff/land, setpoint rules, failsafes."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.sim.autopilot.ardupilot import ArduCopter
from gcs_tau.sim.autopilot.base import ACCEPTED, FAILED, TEMP_REJECTED, UNSUPPORTED, Setpoint
from gcs_tau.sim.autopilot.px4 import PX4
from gcs_tau.sim.dynamics import FleetDynamics

HOME = (47.397742, 8.545594, 488.0)
DT = 0.01
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
CUSTOM = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)


class Sim:
    """One vehicle, stepped deterministically on the sim clock."""

    def __init__(self, cls, **kw):
        self.d = FleetDynamics(1)
        self.ap = cls(0, self.d, 1, HOME, **kw)
        self.t = 0.0

    def run(self, seconds: float, each=None) -> None:
        for _ in range(round(seconds / DT)):
            if each is not None:
                each(self)
            self.d.step(DT)
            self.t += DT
            self.ap.update(self.t, DT)

    def cmd(self, cmd: int, *p: float) -> int:
        params = list(p) + [0.0] * (7 - len(p))
        return self.ap.command(cmd, params, self.t)

    def mode(self, name: str) -> int:
        return self.ap.request_mode(name, self.t)

    @property
    def alt(self) -> float:
        return float(-self.d.p[0, 2])


def _ap_airborne(alt: float = 10.0) -> Sim:
    s = Sim(ArduCopter)
    s.run(1.5)
    assert s.mode("GUIDED") == ACCEPTED
    assert s.cmd(ARM, 1) == ACCEPTED
    assert s.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == ACCEPTED
    s.run(alt / 2.5 + 3.0)
    assert abs(s.alt - alt) < 0.2
    return s


def test_ardupilot_boot_state_and_heartbeat_fields():
    s = Sim(ArduCopter)
    typ, autopilot, base, custom, status = s.ap.heartbeat_fields(0.0)
    assert (typ, autopilot, custom) == (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0)
    assert base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not base & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    s.run(1.5)
    s.mode("GUIDED")
    s.cmd(ARM, 1)
    _t, _a, base, custom, status = s.ap.heartbeat_fields(s.t)
    assert custom == 4 and base & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and status == mavlink.MAV_STATE_ACTIVE


def test_ardupilot_arming_rules():
    s = Sim(ArduCopter)
    assert s.cmd(ARM, 1) == FAILED  # no position estimate yet
    assert any("PreArm" in t for _sev, t in s.ap.texts)
    s.run(1.5)
    assert s.mode("LAND") == ACCEPTED
    assert s.cmd(ARM, 1) == FAILED  # LAND is not armable
    assert s.mode("GUIDED") == ACCEPTED and s.cmd(ARM, 1) == ACCEPTED and s.ap.armed
    refuse = Sim(ArduCopter, refuse_arm=True)
    refuse.run(1.5)
    refuse.mode("GUIDED")
    assert refuse.cmd(ARM, 1) == FAILED and not refuse.ap.armed
    assert refuse.cmd(ARM, 1, 2989) == FAILED  # a failing vehicle is not forced


def test_ardupilot_takeoff_needs_guided_and_armed_and_disarm_needs_ground():
    s = Sim(ArduCopter)
    s.run(1.5)
    assert s.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == FAILED  # disarmed, STABILIZE
    s.mode("GUIDED")
    assert s.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == FAILED  # disarmed
    s.cmd(ARM, 1)
    assert s.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == ACCEPTED
    s.run(2.0)
    assert s.ap.landed_state() == mavlink.MAV_LANDED_STATE_TAKEOFF
    s.run(4.0)
    assert abs(s.alt - 10.0) < 0.2 and s.ap.mode == "GUIDED"
    assert s.cmd(ARM, 0) == FAILED and s.ap.armed  # no disarm in the air
    assert s.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == FAILED  # already flying


def test_ardupilot_auto_disarms_after_disarm_delay_on_the_ground():
    s = Sim(ArduCopter)
    s.run(1.5)
    s.mode("GUIDED")
    s.cmd(ARM, 1)
    s.run(9.5)
    assert s.ap.armed
    s.run(1.0)
    assert not s.ap.armed


def test_ardupilot_ignores_setpoints_outside_guided():
    s = _ap_airborne()
    s.mode("LOITER")
    assert not s.ap.setpoint(Setpoint(s.t, np.array([20.0, 0.0, -10.0]), None, None, None), s.t)
    s.run(3.0)
    assert abs(s.d.p[0, 0]) < 0.1
    s.mode("GUIDED")
    assert s.ap.setpoint(Setpoint(s.t, np.array([20.0, 0.0, -10.0]), None, None, None), s.t)
    s.run(12.0)
    assert abs(s.d.p[0, 0] - 20.0) < 0.2


def test_ardupilot_guided_targets_follow_the_setpoints_kinematic_path_between_setpoints():
    # AC_PosControl::input_pos_vel_accel_xy advances GUIDED's position and velocity targets by the
    # setpoint's acceleration every loop: a ground station that stalls mid-acceleration leaves the
    # vehicle on its path, not behind it
    s = _ap_airborne()
    p0 = s.d.p[0].copy()
    a = np.array([1.0, 0.0, 0.0])
    s.ap.setpoint(Setpoint(s.t, p0.copy(), np.zeros(3), a, None), s.t)
    s.run(2.0)  # no new setpoint for 2 s (< GUID_TIMEOUT)
    assert s.d.p[0, 0] - p0[0] == pytest.approx(0.5 * 1.0 * 2.0**2, abs=0.25)
    assert s.d.v[0, 0] == pytest.approx(2.0, abs=0.25)


def test_ardupilot_guid_timeout_zeroes_velocity_and_holds():
    s = _ap_airborne()
    s.ap.setpoint(Setpoint(s.t, None, np.array([2.0, 0.0, 0.0]), None, None), s.t)  # velocity only
    s.run(2.9)
    assert s.d.v[0, 0] > 1.5
    s.run(3.0)  # past GUID_TIMEOUT = 3 s: stop and hold
    held = s.d.p[0, 0]
    s.run(3.0)
    assert abs(s.d.v[0, 0]) < 0.05 and abs(s.d.p[0, 0] - held) < 0.05
    assert 4.0 < held < 8.0


def test_ardupilot_stops_on_position_plus_acceleration():
    s = _ap_airborne()
    s.ap.setpoint(Setpoint(s.t, None, np.array([3.0, 0.0, 0.0]), None, None), s.t)
    s.run(1.0)
    ok = s.ap.setpoint(Setpoint(s.t, np.array([50.0, 0.0, -10.0]), None, np.array([1.0, 0.0, 0.0]), None), s.t)
    assert not ok
    s.run(4.0)
    assert abs(s.d.v[0, 0]) < 0.1 and s.d.p[0, 0] < 10.0


def test_ardupilot_land_and_rtl():
    s = _ap_airborne(12.0)
    s.ap.setpoint(Setpoint(s.t, np.array([10.0, 5.0, -12.0]), None, None, None), s.t)
    s.run(8.0)
    assert s.mode("RTL") == ACCEPTED
    s.run(40.0)
    assert s.ap.landed() and not s.ap.armed
    assert np.hypot(s.d.p[0, 0], s.d.p[0, 1]) < 0.6
    s2 = _ap_airborne(4.0)
    assert s2.cmd(mavlink.MAV_CMD_NAV_LAND) == ACCEPTED and s2.ap.mode == "LAND"
    s2.run(12.0)
    assert s2.ap.landed() and not s2.ap.armed


def test_ardupilot_unknown_mode_and_command():
    s = Sim(ArduCopter)
    s.run(1.5)
    assert s.cmd(mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, 99) == FAILED
    assert s.cmd(mavlink.MAV_CMD_DO_SET_MODE, 0, 4) == UNSUPPORTED  # custom mode flag missing
    assert s.cmd(mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, 4) == ACCEPTED and s.ap.mode == "GUIDED"
    assert s.cmd(mavlink.MAV_CMD_DO_WINCH) == UNSUPPORTED


def _px4_stream(s: Sim, pos, every: int = 5):
    """Callback sending a LOCAL_NED position setpoint every ``every`` steps (100/every Hz)."""
    count = {"k": 0}

    def each(sim: Sim) -> None:
        if count["k"] % every == 0:
            sim.ap.setpoint(Setpoint(sim.t, np.array(pos, float), None, None, None), sim.t)
        count["k"] += 1

    return each


def test_px4_offboard_needs_a_stream_above_2hz():
    s = Sim(PX4)
    s.run(1.5)
    assert s.ap.mode == "LOITER"
    assert s.mode("OFFBOARD") == TEMP_REJECTED  # nothing streamed
    s.run(2.0, _px4_stream(s, [0, 0, -5], every=100))  # 1 Hz
    assert s.mode("OFFBOARD") == TEMP_REJECTED
    s.run(1.0, _px4_stream(s, [0, 0, -5], every=5))  # 20 Hz
    assert s.mode("OFFBOARD") == ACCEPTED
    assert s.cmd(ARM, 1) == ACCEPTED
    s.run(6.0, _px4_stream(s, [3, 4, -5], every=5))
    np.testing.assert_allclose(s.d.p[0], [3, 4, -5], atol=0.2)


def test_px4_leaves_offboard_after_com_of_loss_t():
    s = Sim(PX4)
    s.run(1.5)
    s.run(0.5, _px4_stream(s, [0, 0, -5]))
    s.mode("OFFBOARD")
    s.cmd(ARM, 1)
    s.run(6.0, _px4_stream(s, [0, 0, -5]))
    assert s.ap.mode == "OFFBOARD"
    s.run(0.9)
    assert s.ap.mode == "OFFBOARD"
    s.run(0.3)  # > COM_OF_LOSS_T = 1 s without setpoints: failsafe to Position mode, which without RC lands
    assert s.ap.mode == "POSCTL" and s.ap.armed
    s.run(3.0)
    assert 1.0 < s.alt < 4.5  # descending
    s.run(12.0)
    assert s.ap.landed() and not s.ap.armed
    assert s.ap.mode == "OFFBOARD"  # disarmed, PX4 reports the mode the landing started from again


def test_px4_takeoff_land_and_auto_disarm():
    s = Sim(PX4)
    assert s.cmd(ARM, 1) == TEMP_REJECTED  # no position estimate yet
    s.run(1.5)
    assert s.cmd(ARM, 1) == ACCEPTED
    assert s.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, float("nan")) == ACCEPTED
    assert s.ap.mode == "TAKEOFF"
    s.run(5.0)
    assert s.ap.mode == "LOITER" and abs(s.alt - 2.5) < 0.2  # MIS_TAKEOFF_ALT
    assert s.cmd(ARM, 0) == TEMP_REJECTED
    assert s.cmd(mavlink.MAV_CMD_NAV_LAND) == ACCEPTED and s.ap.mode == "LAND"
    s.run(5.0)
    assert s.ap.landed() and s.ap.armed
    s.run(2.5)  # COM_DISARM_LAND = 2 s
    assert not s.ap.armed
    p2 = Sim(PX4)
    p2.run(1.5)
    p2.cmd(ARM, 1)
    p2.run(10.5)  # COM_DISARM_PRFLT = 10 s without takeoff
    assert not p2.ap.armed


def test_px4_mode_numbers_and_refusals():
    s = Sim(PX4)
    s.run(1.5)
    main_sub = {"POSCTL": (3, 0), "LOITER": (4, 3), "LAND": (4, 6), "OFFBOARD": (6, 0)}
    for name, (main, sub) in main_sub.items():
        if name == "OFFBOARD":
            continue
        assert s.cmd(mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, main, sub) == ACCEPTED
        assert s.ap.mode == name and s.ap.custom_mode() == (main << 16) | (sub << 24)
    assert s.cmd(ARM, 1) == TEMP_REJECTED  # LAND is not armable
    assert s.cmd(mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, 9, 0) == UNSUPPORTED


def test_calibrated_personalities_boot_and_take_off_as_the_real_stacks_measured():
    """``calibrated``: arming only once the real stack's boot sequence allows it (ArduCopter 4.6 SITL
    ~42 s, PX4 1.15 SIH ~36 s) and the climb starting TAKEOFF_DELAY after the takeoff (spool-up,
    takeoff ramp), as ``benchmarks/bench_sim_vs_real.py`` measured the real stacks."""
    for cls, takeoff in ((ArduCopter, lambda s: s.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)),
                         (PX4, lambda s: s.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, float("nan"), float("nan"), float("nan"), HOME[2] + 3.0))):
        s = Sim(cls, calibrated=True)
        s.run(cls.REAL_BOOT["armable"] - 1.0)
        if cls is ArduCopter:
            assert s.mode("GUIDED") in (ACCEPTED, FAILED)
        assert s.cmd(ARM, 1) != ACCEPTED  # still booting
        # ArduCopter 4.6 SITL reports its pre-arm checks passing (~24 s) long before it can arm (~42 s)
        prearm = bool(s.ap.sensors_health(s.t) & mavlink.MAV_SYS_STATUS_PREARM_CHECK)
        assert prearm == (cls.REAL_BOOT["prearm"] < s.t), cls.__name__
        s.run(1.5)
        if cls is ArduCopter:
            assert s.mode("GUIDED") == ACCEPTED
        assert s.cmd(ARM, 1) == ACCEPTED
        assert takeoff(s) == ACCEPTED
        s.run(cls.TAKEOFF_DELAY - 0.2)
        assert s.alt < 0.05, cls.__name__  # still on the ground: spooling up
        s.run(4.0)
        assert s.alt > 2.0, cls.__name__


def _min_jerk(t: float, length: float = 16.0, duration: float = 10.0) -> tuple[float, float, float]:
    """Rest-to-rest minimum-jerk move: position m, velocity m/s, acceleration m/s^2 at ``t`` s."""
    s = min(max(t / duration, 0.0), 1.0)
    return (length * (10 * s**3 - 15 * s**4 + 6 * s**5), length / duration * (30 * s**2 - 60 * s**3 + 30 * s**4),
            length / duration**2 * (60 * s - 180 * s**2 + 120 * s**3))


def _fly_min_jerk(s: Sim) -> np.ndarray:
    """Stream the :func:`_min_jerk` move north at 20 Hz for 14 s from where ``s`` hovers; rows of
    (s since the move began, m ahead of the path)."""
    p0, t0 = s.d.p[0].copy(), s.t
    along: list[tuple[float, float]] = []

    def stream(sim: Sim) -> None:
        t = sim.t - t0
        q, v, a = _min_jerk(t)
        if round(t / DT) % 5 == 0:
            target = p0 + np.array([q, 0.0, 0.0])
            sim.ap.setpoint(Setpoint(sim.t, target, np.array([v, 0.0, 0.0]), np.array([a, 0.0, 0.0]), None), sim.t)
        along.append((t, float(sim.d.p[0, 0] - p0[0]) - q))

    s.run(14.0, stream)
    return np.array(along)


def _arducopter_hovering_in_guided(calibrated: bool) -> Sim:
    """A simulated ArduCopter booted, armed in GUIDED and hovering 5 m up (10 s after its takeoff)."""
    s = Sim(ArduCopter, calibrated=calibrated)
    s.run(ArduCopter.REAL_BOOT["armable"] + 0.5 if calibrated else 1.5)
    assert s.mode("GUIDED") == ACCEPTED and s.cmd(ARM, 1) == ACCEPTED
    assert s.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == ACCEPTED
    s.run(10.0)
    return s


def test_calibrated_arducopter_lags_its_path_at_speed_and_overshoots_while_slowing_as_the_real_stack():
    """ArduCopter 4.6 SITL flew the real-stack crossing 0.24 m behind its plan at top speed and then
    0.25 m ahead of it while slowing down (docs/simulator.md); the calibrated personality does the
    same on a 16 m move (3 m/s peak at 5 s), the default one tracks it to a few cm."""
    for calibrated in (True, False):
        s = _arducopter_hovering_in_guided(calibrated)
        e = _fly_min_jerk(s)
        speeding, slowing = e[(e[:, 0] > 2.0) & (e[:, 0] < 5.0), 1], e[(e[:, 0] > 6.0) & (e[:, 0] < 10.0), 1]
        if calibrated:
            assert speeding.min() < -0.1 and slowing.max() > 0.1, (speeding.min(), slowing.max())
        else:
            assert np.abs(e[:, 1]).max() < 0.05
        assert abs(e[-1, 1]) < 0.05  # and both come to rest on the goal


def test_calibrated_px4_acts_on_its_setpoints_late_and_its_estimate_settles_after_the_first_flight():
    """PX4 1.15 SIH followed its own echoed target 0.045 s late on average and its estimate wandered
    ~1.3x more in the first 25 s of its first flight after power-on (docs/simulator.md): the calibrated
    personality acts on the setpoint received SETPOINT_LAG s before, and scales its wander so; the
    default one acts on the latest setpoint."""
    for calibrated in (True, False):
        s = Sim(PX4, calibrated=calibrated)
        s.run(PX4.REAL_BOOT["armable"] + 0.5 if calibrated else 1.5)
        gain, tau = PX4.ESTIMATE_SETTLE
        assert s.ap.wander_scale(s.t) == pytest.approx(1.0 + gain)  # on the ground before the first flight
        assert s.cmd(ARM, 1) == ACCEPTED
        assert s.cmd(mavlink.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, float("nan"), float("nan"), float("nan"), HOME[2] + 3.0) == ACCEPTED
        s.run(15.0)
        took_off = s.ap.first_airborne
        assert took_off is not None and s.ap.wander_scale(took_off + tau) == pytest.approx(1.0 + gain / np.e)
        hover = s.d.p[0].copy()
        sps = [Setpoint(s.t + 0.05 * k, hover + np.array([0.1 * k, 0.0, 0.0]), np.zeros(3), None, None) for k in range(4)]
        s.ap.setpoint(sps[0], s.t)
        assert s.mode("OFFBOARD") == ACCEPTED
        for sp in sps[1:]:
            s.ap.setpoint(sp, sp.t)
        acted = s.ap.acted_setpoint(sps[-1].t + 0.01)
        assert acted is (sps[-2] if calibrated else sps[-1])


def test_calibrated_arducopter_acts_on_the_path_its_setpoints_gave_setpoint_lag_s_before():
    """ArduCopter 4.6 SITL was seen ~0.01 s later than the simulated one (docs/simulator.md): the
    calibrated personality's GUIDED targets are the kinematic path of its setpoints as it was
    SETPOINT_LAG s before; the default one's are the path now."""
    for calibrated in (True, False):
        s = _arducopter_hovering_in_guided(calibrated)
        hover, vel = s.d.p[0].copy(), np.array([2.0, 0.0, 0.0])
        first = Setpoint(s.t, hover, vel, np.zeros(3), None)
        assert s.ap.setpoint(first, s.t)
        second = Setpoint(s.t + 0.05, hover + 0.1 * np.array([1.0, 0.0, 0.0]), vel, np.zeros(3), None)
        assert s.ap.setpoint(second, second.t)
        now = second.t + 0.005  # the second one arrived 0.005 s ago: the calibrated vehicle still follows the first
        s.ap.track_update(now)
        lag = ArduCopter.SETPOINT_LAG if calibrated else 0.0
        expected = (first if calibrated else second).advanced(now - lag - (first if calibrated else second).t)[0]
        assert np.allclose(s.d.tgt_pos[0], expected), (calibrated, s.d.tgt_pos[0], expected)
