"""What one simulated vehicle sends: per-message intervals on the sim clock, and the message builders.

Telemetry is scheduled per message id (defaults :data:`DEFAULT_RATES_HZ`, or only the HEARTBEAT for a
personality that streams nothing unasked (``STREAMS_UNASKED``: ArduPilot), changed by
MAV_CMD_SET_MESSAGE_INTERVAL and the legacy REQUEST_DATA_STREAM groups). A HEARTBEAT
also goes out at once when the mode or arming changes, STATUSTEXTs as soon as the
autopilot queues them, HOME_POSITION and GPS_GLOBAL_ORIGIN once the position estimate is
good. Times are sim seconds.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from gcs_tau.mavlink.dialect import mavlink, message_id
from gcs_tau.sim.autopilot.base import ACCEPTED, PREARM, SENSORS, UNSUPPORTED, AutopilotModel
from gcs_tau.sim.dynamics import FleetDynamics

M = mavlink
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 5.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 2.0,
}
"""Telemetry sent without being asked (Hz, sim time) by a personality that streams unasked (PX4: ``mavlink
start -m normal``'s order of magnitude; its own ``EXTRA_RATES_HZ`` on top); the rates of ``interval 0``."""

STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
}
"""ArduPilot's legacy REQUEST_DATA_STREAM groups (the subset simulated)."""


class Telemetry:
    """Telemetry of one vehicle: ``model`` drives row ``model.i`` of ``dyn``; packets go out through ``mav``.

    ``pos_noise`` (m, standard deviation) is added to the reported positions with draws
    from ``rng``. From sim time ``mute_at`` on only HEARTBEATs are sent (a fault: the streams stop).
    """

    def __init__(self, mav: mavlink.MAVLink, model: AutopilotModel, dyn: FleetDynamics, *,
                 rng: np.random.Generator, pos_noise: float = 0.0, mute_at: float | None = None) -> None:
        self.mav = mav
        self.mute_at = mute_at
        self.ap = model
        self.dyn = dyn
        self.i = model.i
        self.rng = rng
        self.pos_noise = float(pos_noise)
        sig_n, sig_e, sig_d, tau = model.ESTIMATE_WANDER if model.calibrated else (0.0, 0.0, 0.0, 1.0)
        self.wander_sigma = np.array([sig_n, sig_e, sig_d])
        self.wander_tau = float(tau)
        self.wander_unit = self.rng.normal(0.0, 1.0, 3)
        """the position estimate's error now in units of its sigmas (3,): a unit Gauss-Markov process per axis;
        the error is ``wander_unit * wander_sigma * model.wander_scale(now)`` m NED (calibrated personalities)"""
        self._wander_t = 0.0
        unasked = DEFAULT_RATES_HZ if model.STREAMS_UNASKED else {M.MAVLINK_MSG_ID_HEARTBEAT: 1.0}
        self.default_rates: dict[int, float] = {**unasked, **{message_id(n): hz for n, hz in model.EXTRA_RATES_HZ.items()}}
        """message id -> Hz (sim time) it streams unasked (its personality's defaults)"""
        self.intervals: dict[int, float] = {k: 1.0 / v for k, v in self.default_rates.items()}
        """message id -> interval (sim s) of the messages streamed"""
        self.next_due: dict[int, float] = dict.fromkeys(self.intervals, 0.0)
        self._next_any = 0.0
        self.sent_home = False

    def service(self, now: float) -> None:
        """Send every message due at sim time ``now`` (and a HEARTBEAT on a mode/arming change)."""
        ap = self.ap
        if ap.changed:
            ap.changed = False
            self.send(M.MAVLINK_MSG_ID_HEARTBEAT, now)
            self.next_due[M.MAVLINK_MSG_ID_HEARTBEAT] = now + self.intervals.get(M.MAVLINK_MSG_ID_HEARTBEAT, 1.0)
        while ap.texts:
            sev, text = ap.texts.popleft()
            self.mav.send(self.mav.statustext_encode(sev, text.encode()))
        if not self.sent_home and ap.has("origin", now):
            self.sent_home = True
            self.send(M.MAVLINK_MSG_ID_HOME_POSITION, now)
            self.send(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, now)
        if now < self._next_any:
            return
        nxt = math.inf
        for mid, due in self.next_due.items():
            if due <= now:
                self.send(mid, now)
                interval = self.intervals[mid]
                due = due + interval if due + interval > now else now + interval
                self.next_due[mid] = due
            nxt = min(nxt, due)
        self._next_any = nxt

    def knows(self, msg_id: int) -> bool:
        """Whether this vehicle can produce message ``msg_id`` at all."""
        return msg_id in _BUILDERS

    def build(self, msg_id: int, now: float) -> mavlink.MAVLink_message | None:
        """Message ``msg_id`` as of sim time ``now``; None if unknown or not available yet."""
        build = _BUILDERS.get(msg_id)
        return None if build is None else build(self, now)

    def send(self, msg_id: int, now: float) -> bool:
        """Send one message by id now; False if this vehicle cannot produce it (yet) or is muted (:attr:`mute_at`)."""
        if self.mute_at is not None and now >= self.mute_at and msg_id != M.MAVLINK_MSG_ID_HEARTBEAT:
            return False
        msg = self.build(msg_id, now)
        if msg is None:
            return False
        self.mav.send(msg)
        return True

    def interval(self, msg_id: int) -> float | None:
        """Streaming interval of ``msg_id`` (sim s), None when it is not streamed."""
        return self.intervals.get(msg_id)

    def set_interval(self, msg_id: int, interval_us: float, now: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, > 0 interval (us, sim time); MAV_RESULT."""
        if msg_id not in _BUILDERS:
            return UNSUPPORTED
        if interval_us < 0:
            self.intervals.pop(msg_id, None)
            self.next_due.pop(msg_id, None)
        else:
            if interval_us == 0:
                if msg_id not in self.default_rates:
                    self.intervals.pop(msg_id, None)
                    self.next_due.pop(msg_id, None)
                    self._next_any = 0.0
                    return ACCEPTED
                interval = 1.0 / self.default_rates[msg_id]
            else:
                interval = max(interval_us * 1e-6, 0.001)
            self.intervals[msg_id] = interval
            self.next_due[msg_id] = now
        self._next_any = 0.0
        return ACCEPTED

    def request_data_stream(self, stream_id: int, rate_hz: int, start: bool, now: float) -> None:
        """REQUEST_DATA_STREAM: start (at ``rate_hz``) or stop one of :data:`STREAM_GROUPS`, or all of them."""
        groups = list(STREAM_GROUPS) if stream_id == M.MAV_DATA_STREAM_ALL else [stream_id]
        for g in groups:
            for mid in STREAM_GROUPS.get(g, ()):
                if start and rate_hz > 0:
                    self.set_interval(mid, 1e6 / rate_hz, now)
                else:
                    self.set_interval(mid, -1, now)

    # ------------------------------------------------------------------ shared pieces of the builders
    def noisy_ned(self, now: float) -> np.ndarray:
        """The vehicle's LOCAL_NED position estimate (3,) m at sim time ``now``: the true position
        plus the estimate's wander (calibrated: larger until the first flight has settled) and the white
        position noise."""
        p = self.dyn.p[self.i]
        if self.wander_sigma.any():
            dt = max(0.0, now - self._wander_t)
            self._wander_t = max(now, self._wander_t)
            phi = np.exp(-dt / self.wander_tau)
            self.wander_unit = self.wander_unit * phi + np.sqrt(1.0 - phi * phi) * self.rng.standard_normal(3)
            p = p + self.wander_unit * self.wander_sigma * self.ap.wander_scale(now)
        if self.pos_noise > 0.0:
            p = p + self.rng.normal(0.0, self.pos_noise, 3)
        return p

    def noisy_global(self, now: float) -> tuple[float, float, float]:
        """The vehicle's position estimate (lat deg, lon deg, alt m AMSL) at sim time ``now``."""
        return self.ap.local_to_global(self.noisy_ned(now))


def boot_ms(now: float) -> int:
    """``time_boot_ms`` of sim time ``now`` (s); the vehicle boots at sim time 0."""
    return int(now * 1000.0) & 0xFFFFFFFF


# ---------------------------------------------------------------------- builders


def _heartbeat(tm: Telemetry, now: float) -> mavlink.MAVLink_message | None:
    if not tm.ap.has("heartbeat", now):
        return None  # still starting (calibrated: the real stack's first HEARTBEAT)
    return tm.mav.heartbeat_encode(*tm.ap.heartbeat_fields(now), 3)


def _sys_status(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    volt, cur, rem = tm.ap.battery()
    health = tm.ap.sensors_health(now)
    present = SENSORS | PREARM
    return tm.mav.sys_status_encode(present, present, health, 200, int(volt * 1000), int(cur * 100), rem,
                                    0, 0, 0, 0, 0, 0)


def _battery_status(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    volt, cur, rem = tm.ap.battery()
    cells = [int(volt * 1000)] + [65535] * 9
    return tm.mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
                                        int(cur * 100), int(tm.ap.consumed_mah), -1, rem)


def _system_time(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    return tm.mav.system_time_encode(int(time.time() * 1e6), boot_ms(now))


def _gps_raw_int(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    ready = tm.ap.has("gps_fix", now)
    p = tm.dyn.p[tm.i]  # the receiver's own fix: the true position, with the white noise only (no estimate wander)
    if tm.pos_noise > 0.0:
        p = p + tm.rng.normal(0.0, tm.pos_noise, 3)
    lat, lon, alt = tm.ap.local_to_global(p)
    v = tm.dyn.v[tm.i]
    gs = math.hypot(v[0], v[1])
    cog = int((math.degrees(math.atan2(v[1], v[0])) % 360.0) * 100) if gs > 0.2 else 65535
    return tm.mav.gps_raw_int_encode(int(now * 1e6), 3 if ready else 1, round(lat * 1e7),
                                     round(lon * 1e7), int(alt * 1000), 70 if ready else 9999,
                                     110 if ready else 9999, int(gs * 100), cog, 14 if ready else 3,
                                     int(alt * 1000), 300, 500, 100, 0, 0)


def _global_position_int(tm: Telemetry, now: float) -> mavlink.MAVLink_message | None:
    if not tm.ap.has("global", now):
        return None
    lat, lon, alt = tm.noisy_global(now)
    d, i = tm.dyn, tm.i
    v = d.v[i]
    hdg = int((math.degrees(d.yaw[i]) % 360.0) * 100) % 36000
    return tm.mav.global_position_int_encode(boot_ms(now), round(lat * 1e7), round(lon * 1e7),
                                             round(alt * 1000), round((alt - tm.ap.home[2]) * 1000),
                                             round(float(v[0]) * 100), round(float(v[1]) * 100),
                                             round(float(v[2]) * 100), hdg)


def _local_position_ned(tm: Telemetry, now: float) -> mavlink.MAVLink_message | None:
    if not tm.ap.has("local", now):
        return None
    p = tm.noisy_ned(now)
    v = tm.dyn.v[tm.i]
    return tm.mav.local_position_ned_encode(boot_ms(now), float(p[0]), float(p[1]), float(p[2]),
                                            float(v[0]), float(v[1]), float(v[2]))


def _attitude(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    d, i = tm.dyn, tm.i
    r = d.rates[i]
    return tm.mav.attitude_encode(boot_ms(now), float(d.roll[i]), float(d.pitch[i]), float(d.yaw[i]),
                                  float(r[0]), float(r[1]), float(r[2]))


def _attitude_quaternion(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    d, i = tm.dyn, tm.i
    cr, sr = math.cos(d.roll[i] / 2), math.sin(d.roll[i] / 2)
    cp, sp = math.cos(d.pitch[i] / 2), math.sin(d.pitch[i] / 2)
    cy, sy = math.cos(d.yaw[i] / 2), math.sin(d.yaw[i] / 2)
    q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
         cr * cp * sy - sr * sp * cy)
    r = d.rates[i]
    return tm.mav.attitude_quaternion_encode(boot_ms(now), *q, float(r[0]), float(r[1]), float(r[2]))


def _odometry(tm: Telemetry, now: float) -> mavlink.MAVLink_message | None:
    if not tm.ap.has("local", now):
        return None
    p, v = tm.noisy_ned(now), tm.dyn.v[tm.i]
    q = _attitude_quaternion(tm, now)
    nan21 = [math.nan] * 21
    return tm.mav.odometry_encode(boot_ms(now) * 1000, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD,
                                  float(p[0]), float(p[1]), float(p[2]), [q.q1, q.q2, q.q3, q.q4],
                                  float(v[0]), float(v[1]), float(v[2]), q.rollspeed, q.pitchspeed, q.yawspeed,
                                  nan21, nan21, 0, M.MAV_ESTIMATOR_TYPE_NAIVE, 100)


def _highres_imu(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    d, i = tm.dyn, tm.i
    a, r = d.a[i], d.rates[i]
    return tm.mav.highres_imu_encode(boot_ms(now) * 1000, float(a[0]), float(a[1]), float(a[2]) - 9.81,
                                     float(r[0]), float(r[1]), float(r[2]), 0.2, 0.0, 0.4, 1013.0, 0.0, 0.0, 20.0, 0x1FFF, 0)


def _vfr_hud(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    d, i = tm.dyn, tm.i
    v = d.v[i]
    gs = math.hypot(v[0], v[1])
    alt = tm.ap.home[2] - float(d.p[i, 2])
    thr = int(min(100.0, max(0.0, 100.0 * tm.ap.HOVER_THROTTLE * float(d.thrust[i]) / 9.80665)))
    return tm.mav.vfr_hud_encode(gs, gs, int(math.degrees(d.yaw[i]) % 360), thr, alt, float(-v[2]))


def _attitude_target(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    """The attitude (as flown, a few tens of ms behind its target), its rates and the collective throttle demand
    before the tilt boost (0-1: ArduCopter's ``attitude_control->get_throttle_in()``, hover at HOVER_THROTTLE)."""
    q = _attitude_quaternion(tm, now)
    d, i = tm.dyn, tm.i
    level = math.cos(float(d.roll[i])) * math.cos(float(d.pitch[i]))
    thrust = min(1.0, max(0.0, tm.ap.HOVER_THROTTLE * float(d.thrust[i]) * level / 9.80665))
    return tm.mav.attitude_target_encode(boot_ms(now), 0, [q.q1, q.q2, q.q3, q.q4], q.rollspeed, q.pitchspeed,
                                         q.yawspeed, thrust)


def _extended_sys_state(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    return tm.mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, tm.ap.landed_state())


def _home_position(tm: Telemetry, now: float) -> mavlink.MAVLink_message | None:
    if not tm.ap.has("origin", now):
        return None
    lat, lon, alt = tm.ap.home
    return tm.mav.home_position_encode(round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                                       0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(now * 1e6))


def _gps_global_origin(tm: Telemetry, now: float) -> mavlink.MAVLink_message | None:
    if not tm.ap.has("origin", now):
        return None
    lat, lon, alt = tm.ap.ekf_origin
    return tm.mav.gps_global_origin_encode(round(lat * 1e7), round(lon * 1e7), round(alt * 1000), int(now * 1e6))


def _mission_current(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    return tm.mav.mission_current_encode(0, 0, M.MISSION_STATE_NO_MISSION, 0)  # no mission stored (MISSION_COUNT 0)


def _autopilot_version(tm: Telemetry, now: float) -> mavlink.MAVLink_message:
    ap = tm.ap
    uid = 0x6763735F74617500 | ap.sysid
    return tm.mav.autopilot_version_encode(ap.capabilities, ap.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                           0x1209, 0x5741, uid, [0] * 18)


_BUILDERS: dict[int, Callable[[Telemetry, float], mavlink.MAVLink_message | None]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: _battery_status,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: _system_time,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: _gps_raw_int,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position_ned,
    M.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: _attitude_quaternion,
    M.MAVLINK_MSG_ID_VFR_HUD: _vfr_hud,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: _attitude_target,
    M.MAVLINK_MSG_ID_ODOMETRY: _odometry,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: _highres_imu,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _extended_sys_state,
    M.MAVLINK_MSG_ID_HOME_POSITION: _home_position,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: _gps_global_origin,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: _mission_current,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: _autopilot_version,
}
