"""ArduPilot Copter and PX4 personalities: modes, arming, commands, setpoint rules, failsafes.

One ``Autopilot`` per simulated vehicle drives row ``i`` of the shared
:class:`~gcs_tau.sim.dynamics.FleetDynamics` (targets, limits, motors). Every time is
*sim time* in seconds (so ``--speedup`` scales every timeout). The endpoint calls
``command``, ``set_mode``, ``setpoint`` for received messages and ``update`` after every
physics step; it reads ``heartbeat_fields``, ``landed_state`` and drains ``texts``
(STATUSTEXT) and ``changed`` (send a HEARTBEAT at once).

Behaviour, with its sources, is described in ``docs/simulator.md``.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from dataclasses import dataclass

import numpy as np

from gcs_tau.core import geo
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.modes import ARDUPILOT_MODES, PX4_MODES, mode_name
from gcs_tau.sim.dynamics import FleetDynamics

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMP_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FAILED = mavlink.MAV_RESULT_FAILED

ARM_FORCE_MAGIC = 2989.0
DISARM_FORCE_MAGIC = 21196.0

ARDUPILOT_PARAMS: dict[str, tuple[float, int]] = {
    # name: (default, MAV_PARAM_TYPE); ArduPilot encodes every value as a float (C cast)
    "SYSID_THISMAV": (1, mavlink.MAV_PARAM_TYPE_INT16),
    "FRAME_CLASS": (1, mavlink.MAV_PARAM_TYPE_INT8),
    "FRAME_TYPE": (1, mavlink.MAV_PARAM_TYPE_INT8),
    "GUID_TIMEOUT": (3.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "DISARM_DELAY": (10, mavlink.MAV_PARAM_TYPE_INT8),
    "RTL_ALT": (1500, mavlink.MAV_PARAM_TYPE_INT32),
    "WPNAV_SPEED": (500, mavlink.MAV_PARAM_TYPE_REAL32),
    "WPNAV_SPEED_UP": (250, mavlink.MAV_PARAM_TYPE_REAL32),
    "WPNAV_SPEED_DN": (150, mavlink.MAV_PARAM_TYPE_REAL32),
    "LAND_SPEED": (50, mavlink.MAV_PARAM_TYPE_INT16),
    "LAND_ALT_LOW": (1000, mavlink.MAV_PARAM_TYPE_INT16),
    "ANGLE_MAX": (3000, mavlink.MAV_PARAM_TYPE_INT16),
    "FS_GCS_ENABLE": (0, mavlink.MAV_PARAM_TYPE_INT8),
    "BATT_CAPACITY": (5000, mavlink.MAV_PARAM_TYPE_INT32),
}
PX4_PARAMS: dict[str, tuple[float, int]] = {
    # PX4 encodes INT32 parameters bytewise in the float field
    "MAV_SYS_ID": (1, mavlink.MAV_PARAM_TYPE_INT32),
    "MAV_TYPE": (2, mavlink.MAV_PARAM_TYPE_INT32),
    "COM_OF_LOSS_T": (1.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "COM_OBL_RC_ACT": (0, mavlink.MAV_PARAM_TYPE_INT32),
    "COM_DISARM_LAND": (2.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "COM_DISARM_PRFLT": (10.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MIS_TAKEOFF_ALT": (2.5, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_TKO_SPEED": (1.5, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_LAND_SPEED": (0.7, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_LAND_ALT1": (10.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_Z_V_AUTO_DN": (1.5, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_Z_V_AUTO_UP": (3.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_XY_CRUISE": (5.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "RTL_RETURN_ALT": (60.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "NAV_DLL_ACT": (0, mavlink.MAV_PARAM_TYPE_INT32),
    "MPC_TILTMAX_AIR": (45.0, mavlink.MAV_PARAM_TYPE_REAL32),
}

SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
)
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK


@dataclass
class Setpoint:
    """A received position target in the vehicle's LOCAL_NED frame (None = field ignored)."""

    t: float
    pos: np.ndarray | None
    vel: np.ndarray | None
    acc: np.ndarray | None
    yaw: float | None


class Autopilot:
    """State machine shared by both personalities; subclasses set the rules."""

    kind = "generic"
    mav_autopilot = mavlink.MAV_AUTOPILOT_GENERIC
    initial_mode = "LOITER"
    modes: dict[str, int] = {}

    def __init__(self, i: int, dyn: FleetDynamics, sysid: int, spawn: tuple[float, float, float],
                 heading: float = 0.0, refuse_arm: bool = False, ready_time: float = 1.0) -> None:
        self.i = i
        self.dyn = dyn
        self.sysid = sysid
        self.home = spawn  # (lat, lon, alt AMSL): home and EKF origin are the spawn point
        self.ekf_origin = spawn
        self.refuse_arm = refuse_arm
        self.ready_time = ready_time
        self.mode = self.initial_mode
        self.armed = False
        self.changed = True
        self.texts: deque[tuple[int, str]] = deque(maxlen=32)
        self.ctl = "ground"
        self.sp: Setpoint | None = None
        self.sp_times: deque[float] = deque(maxlen=16)
        self.arm_time = 0.0
        self.landed_since: float | None = 0.0
        self.took_off = False
        self.takeoff_alt = 0.0
        self.rtl_phase = ""
        self.consumed_mah = 0.0
        self.counts = {"setpoints": 0, "setpoints_ignored": 0, "commands": 0}
        table = ARDUPILOT_PARAMS if self.kind == "ardupilot" else PX4_PARAMS
        self.param_types = {k: t for k, (_v, t) in table.items()}
        self.params = {k: float(v) for k, (v, _t) in table.items()}
        self.params["SYSID_THISMAV" if self.kind == "ardupilot" else "MAV_SYS_ID"] = float(sysid)
        dyn.yaw[i] = heading
        dyn.tgt_yaw[i] = heading
        self._ground()

    # ------------------------------------------------------------------ helpers
    def ready(self, now: float) -> bool:
        """GPS 3D fix and EKF position estimate available."""
        return now >= self.ready_time

    def text(self, severity: int, msg: str) -> None:
        self.texts.append((severity, msg[:50]))

    def _set_mode(self, name: str) -> None:
        if name != self.mode:
            self.mode = name
            self.changed = True

    def _ground(self) -> None:
        d, i = self.dyn, self.i
        d.hold_here(i)
        self.ctl = "ground"

    def _hold(self) -> None:
        d, i = self.dyn, self.i
        if d.landed[i]:
            self._ground()
            return
        d.hold_here(i)
        d.tgt_pos[i, 2] = d.p[i, 2]
        self._limits(self.cruise_speed(), self.climb_speed(), self.descent_speed())
        self.ctl = "hold"

    def _limits(self, xy: float, up: float, dn: float) -> None:
        self.dyn.vmax_xy[self.i] = xy
        self.dyn.vmax_up[self.i] = up
        self.dyn.vmax_dn[self.i] = dn

    def _arm(self, now: float) -> None:
        self.armed = True
        self.dyn.motors[self.i] = True
        self.arm_time = now
        self.took_off = False
        self.changed = True
        self.text(mavlink.MAV_SEVERITY_INFO, "Arming motors" if self.kind == "ardupilot" else "Armed by external command")
        if self.ctl not in ("track",):
            self._ground()

    def _disarm(self, reason: str = "") -> None:
        if not self.armed:
            return
        self.armed = False
        self.dyn.motors[self.i] = False
        self.changed = True
        self.text(mavlink.MAV_SEVERITY_INFO, "Disarming motors" + (f": {reason}" if reason else ""))
        self.ctl = "ground"

    def landed(self) -> bool:
        return bool(self.dyn.landed[self.i])

    def altitude(self) -> float:
        """Height above home (m)."""
        return float(-self.dyn.p[self.i, 2])

    # ------------------------------------------------------------------ personality hooks
    def cruise_speed(self) -> float:
        return 5.0

    def climb_speed(self) -> float:
        return 2.5

    def descent_speed(self) -> float:
        return 1.5

    def base_mode(self) -> int:
        flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def custom_mode(self) -> int:
        return self.modes[self.mode]

    def system_status(self, now: float) -> int:
        if not self.ready(now):
            return mavlink.MAV_STATE_BOOT
        if self.armed and not self.landed():
            return mavlink.MAV_STATE_ACTIVE
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    def heartbeat_fields(self, now: float) -> tuple[int, int, int, int, int]:
        """(type, autopilot, base_mode, custom_mode, system_status) of HEARTBEAT."""
        return (mavlink.MAV_TYPE_QUADROTOR, self.mav_autopilot, self.base_mode(), self.custom_mode(),
                self.system_status(now))

    def landed_state(self) -> int:
        if self.landed():
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.ctl == "takeoff":
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if self.ctl in ("land",) or self.rtl_phase == "land":
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def sensors_health(self, now: float) -> int:
        health = SENSORS if self.ready(now) else SENSORS & ~(mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_AHRS)
        if self.ready(now) and not self.refuse_arm:
            health |= PREARM
        return health

    def battery(self) -> tuple[float, float, int]:
        """(voltage V, current A, remaining %)."""
        cap = 5000.0
        frac = max(0.0, 1.0 - self.consumed_mah / cap)
        current = 0.5 + (15.0 * float(self.dyn.thrust[self.i]) / 9.80665 if self.armed else 0.0)
        volt = 4 * (3.5 + 0.7 * frac) - 0.01 * current
        return volt, current, int(round(100 * frac))

    def param_encode(self, name: str) -> float:
        """The float carried in PARAM_VALUE (C cast for ArduPilot, bytewise INT32 for PX4)."""
        value = self.params[name]
        if self.kind == "px4" and self.param_types[name] == mavlink.MAV_PARAM_TYPE_INT32:
            return struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return float(value)

    def param_decode(self, name: str, raw: float) -> float:
        if self.kind == "px4" and self.param_types[name] == mavlink.MAV_PARAM_TYPE_INT32:
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return float(raw)

    # ------------------------------------------------------------------ commands
    def command(self, cmd: int, p: list[float], now: float) -> int:
        """Handle COMMAND_LONG/COMMAND_INT ``cmd`` with params ``p`` (7 floats); returns MAV_RESULT."""
        self.counts["commands"] += 1
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                return self.cmd_arm(now, force=abs(p[1] - ARM_FORCE_MAGIC) < 0.5)
            return self.cmd_disarm(now, force=abs(p[1] - DISARM_FORCE_MAGIC) < 0.5)
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            return self.cmd_do_set_mode(p, now)
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            return self.cmd_takeoff(p, now)
        if cmd == mavlink.MAV_CMD_NAV_LAND:
            return self.request_mode("LAND", now)
        if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.request_mode("RTL", now)
        return UNSUPPORTED

    def arm_refusal(self, now: float) -> str | None:
        """Why arming is refused now (None if allowed)."""
        ap = self.kind == "ardupilot"
        if not self.ready(now):
            return "PreArm: Need Position Estimate" if ap else "Preflight Fail: No valid position estimate"
        if self.refuse_arm:
            return "PreArm: Battery below minimum arming voltage" if ap else "Preflight Fail: Battery unhealthy"
        if not self.mode_allows_arming():
            return "Arm: Mode not armable" if ap else f"Arming denied: {self.mode} mode not armable"
        return None

    def mode_allows_arming(self) -> bool:
        return True

    def arm_failure_result(self) -> int:
        return FAILED

    def cmd_arm(self, now: float, force: bool) -> int:
        if self.armed:
            return ACCEPTED
        why = self.arm_refusal(now)
        if why is not None and not (force and self.ready(now) and not self.refuse_arm):
            self.text(mavlink.MAV_SEVERITY_CRITICAL, why)
            return self.arm_failure_result()
        self._arm(now)
        return ACCEPTED

    def cmd_disarm(self, now: float, force: bool) -> int:
        if not self.armed:
            return ACCEPTED
        if not self.landed() and not force:
            self.text(mavlink.MAV_SEVERITY_CRITICAL, "Disarm refused: vehicle in air" if self.kind == "ardupilot"
                      else "Disarming denied: not landed")
            return self.arm_failure_result()
        self._disarm("commanded")
        return ACCEPTED

    def cmd_do_set_mode(self, p: list[float], now: float) -> int:
        raise NotImplementedError

    def set_mode_message(self, base_mode: int, custom_mode: int, now: float) -> int:
        """SET_MODE message (custom_mode as in HEARTBEAT)."""
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return UNSUPPORTED
        name = next((k for k, v in self.modes.items() if v == custom_mode), None)
        if name is None:
            return self.unknown_mode_result()
        return self.request_mode(name, now)

    def unknown_mode_result(self) -> int:
        return FAILED

    def request_mode(self, name: str, now: float) -> int:
        """Switch to mode ``name`` if the rules allow it; returns MAV_RESULT."""
        raise NotImplementedError

    def cmd_takeoff(self, p: list[float], now: float) -> int:
        raise NotImplementedError

    # ------------------------------------------------------------------ behaviour entry points
    def _enter_mode(self, name: str, now: float) -> None:
        self._set_mode(name)
        kind = self.behaviour(name)
        if kind == "land":
            self._start_land()
        elif kind == "rtl":
            self._start_rtl()
        elif kind == "offboard":
            self._start_track(now)
        else:
            self._hold()

    def behaviour(self, name: str) -> str:
        """hold | land | rtl | offboard | takeoff for a mode name."""
        raise NotImplementedError

    def _start_land(self) -> None:
        if self.landed():
            self._ground()
            self.ctl = "land"
            return
        d, i = self.dyn, self.i
        d.hold_here(i)
        d.use_pos[i, 2] = False
        self.ctl = "land"
        self._update_land_speed()

    def _update_land_speed(self) -> None:
        d, i = self.dyn, self.i
        speed = self.land_speed_low() if self.altitude() < self.land_alt_low() else self.descent_speed()
        d.tgt_vel[i] = (0.0, 0.0, speed)
        self._limits(self.cruise_speed(), self.climb_speed(), max(speed, 0.1))

    def land_speed_low(self) -> float:
        return 0.5

    def land_alt_low(self) -> float:
        return 10.0

    def rtl_alt(self) -> float:
        return 15.0

    def _start_rtl(self) -> None:
        if self.landed():
            self._ground()
            return
        d, i = self.dyn, self.i
        d.hold_here(i)
        d.tgt_pos[i, 2] = min(d.p[i, 2], -self.rtl_alt())
        self._limits(self.cruise_speed(), self.climb_speed(), self.descent_speed())
        self.ctl = "rtl"
        self.rtl_phase = "climb"

    def _start_track(self, now: float) -> None:
        self.ctl = "track"
        self._limits(15.0, 6.0, 4.0)
        if self.sp is None or self.landed():
            self.dyn.hold_here(self.i)

    def _start_takeoff(self, alt_rel: float) -> None:
        d, i = self.dyn, self.i
        d.hold_here(i)
        d.tgt_pos[i, 2] = -alt_rel
        self.takeoff_alt = alt_rel
        self._limits(self.cruise_speed(), self.takeoff_speed(), self.descent_speed())
        self.ctl = "takeoff"

    def takeoff_speed(self) -> float:
        return 2.5

    # ------------------------------------------------------------------ setpoints
    def setpoint(self, sp: Setpoint, now: float) -> bool:
        """A SET_POSITION_TARGET_* converted to LOCAL_NED; True if it is followed."""
        raise NotImplementedError

    def _apply_setpoint(self, now: float) -> None:
        """Write the current setpoint (extrapolated for ArduPilot) into the dynamics targets."""
        sp = self.sp
        d, i = self.dyn, self.i
        if sp is None:
            return
        age = now - sp.t
        vel = sp.vel if sp.vel is not None else np.zeros(3)
        acc = sp.acc if sp.acc is not None else np.zeros(3)
        if sp.pos is not None:
            pos = sp.pos + (vel * age if self.extrapolates() else 0.0)
            d.tgt_pos[i] = pos
            d.use_pos[i] = True
        else:
            d.use_pos[i] = False
        d.tgt_vel[i] = vel
        d.tgt_acc[i] = acc
        if sp.yaw is not None:
            d.tgt_yaw[i] = sp.yaw

    def extrapolates(self) -> bool:
        return False

    # ------------------------------------------------------------------ periodic
    def update(self, now: float, dt: float) -> None:
        """Advance timers and mode logic after a physics step at sim time ``now``."""
        d, i = self.dyn, self.i
        _v, current, _r = self.battery()
        self.consumed_mah += current * dt / 3.6
        landed = self.landed()
        if not landed:
            self.took_off = True
            self.landed_since = None
        elif self.landed_since is None:
            self.landed_since = now
        if self.ctl == "takeoff":
            if d.p[i, 2] <= d.tgt_pos[i, 2] + 0.1:
                self.takeoff_done(now)
        elif self.ctl == "land":
            if not landed:
                self._update_land_speed()
        elif self.ctl == "rtl":
            self._update_rtl()
        elif self.ctl == "track":
            self.track_update(now)
        self.auto_disarm(now)

    def _update_rtl(self) -> None:
        d, i = self.dyn, self.i
        if self.rtl_phase == "climb" and d.p[i, 2] <= d.tgt_pos[i, 2] + 0.2:
            self.rtl_phase = "return"
            d.tgt_pos[i, 0:2] = 0.0
        elif self.rtl_phase == "return" and np.hypot(d.p[i, 0], d.p[i, 1]) < 0.5 and np.hypot(d.v[i, 0], d.v[i, 1]) < 0.3:
            self.rtl_phase = "land"
            d.use_pos[i, 2] = False
            d.tgt_pos[i, 0:2] = 0.0
        elif self.rtl_phase == "land":
            if self.landed():
                self.rtl_phase = "done"
            else:
                speed = self.land_speed_low() if self.altitude() < self.land_alt_low() else self.descent_speed()
                d.tgt_vel[i] = (0.0, 0.0, speed)
                self._limits(self.cruise_speed(), self.climb_speed(), max(speed, 0.1))

    def takeoff_done(self, now: float) -> None:
        self._hold()

    def track_update(self, now: float) -> None:
        raise NotImplementedError

    def auto_disarm(self, now: float) -> None:
        raise NotImplementedError

    def global_to_local(self, lat: float, lon: float, alt_amsl: float) -> np.ndarray:
        """A geodetic point as LOCAL_NED metres relative to this vehicle's EKF origin."""
        return geo.geodetic_to_local(lat, lon, alt_amsl, self.ekf_origin, "ned")

    def local_to_global(self, ned: np.ndarray) -> tuple[float, float, float]:
        la, lo, al = geo.local_to_geodetic(ned, self.ekf_origin, "ned")
        return float(la), float(lo), float(al)

    @property
    def mode_label(self) -> str:
        return mode_name(self.kind, self.custom_mode())  # type: ignore[arg-type]


class ArduCopter(Autopilot):
    """ArduPilot Copter 4.5 rules (GUIDED, GUID_TIMEOUT, DISARM_DELAY, MAV_RESULT_FAILED on refusals)."""

    kind = "ardupilot"
    mav_autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    initial_mode = "STABILIZE"
    modes = ARDUPILOT_MODES
    SUPPORTED = ("STABILIZE", "ALT_HOLD", "LOITER", "POSHOLD", "GUIDED", "RTL", "LAND", "BRAKE")
    NEEDS_POSITION = ("LOITER", "POSHOLD", "GUIDED", "RTL", "BRAKE")
    NOT_ARMABLE = ("RTL", "LAND", "BRAKE", "AUTO", "SMART_RTL")

    def base_mode(self) -> int:
        flags = super().base_mode() | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in ("GUIDED", "LOITER", "RTL", "POSHOLD", "BRAKE", "AUTO"):
            flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        return flags

    def system_status(self, now: float) -> int:
        if not self.ready(now):
            return mavlink.MAV_STATE_BOOT
        return mavlink.MAV_STATE_STANDBY if self.landed() and not self.armed else mavlink.MAV_STATE_ACTIVE

    def cruise_speed(self) -> float:
        return self.params["WPNAV_SPEED"] / 100.0

    def climb_speed(self) -> float:
        return self.params["WPNAV_SPEED_UP"] / 100.0

    def descent_speed(self) -> float:
        return self.params["WPNAV_SPEED_DN"] / 100.0

    def takeoff_speed(self) -> float:
        return self.climb_speed()

    def land_speed_low(self) -> float:
        return self.params["LAND_SPEED"] / 100.0

    def land_alt_low(self) -> float:
        return self.params["LAND_ALT_LOW"] / 100.0

    def rtl_alt(self) -> float:
        return self.params["RTL_ALT"] / 100.0

    def mode_allows_arming(self) -> bool:
        return self.mode not in self.NOT_ARMABLE

    def behaviour(self, name: str) -> str:
        return {"GUIDED": "offboard", "LAND": "land", "RTL": "rtl"}.get(name, "hold")

    def cmd_do_set_mode(self, p: list[float], now: float) -> int:
        return self.set_mode_message(int(p[0]), int(p[1]), now)

    def request_mode(self, name: str, now: float) -> int:
        if name not in self.SUPPORTED:
            self.text(mavlink.MAV_SEVERITY_WARNING, "Flight mode change failed")
            return FAILED
        if name in self.NEEDS_POSITION and not self.ready(now):
            self.text(mavlink.MAV_SEVERITY_WARNING, f"Flight mode change failed: {name} requires position")
            return FAILED
        if name == self.mode:
            return ACCEPTED
        self.sp = None
        self._enter_mode(name, now)
        return ACCEPTED

    def cmd_takeoff(self, p: list[float], now: float) -> int:
        # ModeGuided::do_user_takeoff_start: armed, landed, GUIDED; param7 = altitude above home (m)
        if self.mode != "GUIDED" or not self.armed or not self.landed():
            return FAILED
        alt = p[6]
        if not math.isfinite(alt) or alt <= 0.0:
            return FAILED
        self.sp = None
        self._start_takeoff(alt)
        return ACCEPTED

    def setpoint(self, sp: Setpoint, now: float) -> bool:
        self.counts["setpoints"] += 1
        self.sp_times.append(now)
        if self.mode != "GUIDED":  # ArduPilot: "exit if vehicle is not in Guided mode"
            self.counts["setpoints_ignored"] += 1
            return False
        if not self.armed or (self.landed() and self.ctl != "takeoff"):
            # is_disarmed_or_landed(): ground handling until a takeoff command
            self.counts["setpoints_ignored"] += 1
            return False
        use = (sp.pos is not None, sp.vel is not None, sp.acc is not None)
        valid = {(True, False, False), (False, True, False), (False, False, True), (True, True, False),
                 (True, True, True), (False, True, True)}
        if use not in valid:
            # "input is not valid so stop": mode_guided.init() -> hold position here
            self.sp = None
            self.text(mavlink.MAV_SEVERITY_WARNING, "Guided: invalid type_mask, stopping")
            self._hold()
            self.ctl = "track"
            return False
        self.sp = sp
        self.ctl = "track"
        self._limits(15.0, 6.0, 4.0)
        self._apply_setpoint(now)
        return True

    def extrapolates(self) -> bool:
        return True

    def track_update(self, now: float) -> None:
        sp = self.sp
        if sp is None:
            return
        timeout = self.params["GUID_TIMEOUT"]
        if now - sp.t > timeout:
            # GUID_TIMEOUT: zero velocity/acceleration and hold the last position target
            d, i = self.dyn, self.i
            if sp.pos is not None:
                vel = sp.vel if sp.vel is not None else np.zeros(3)
                held = sp.pos + vel * timeout
            else:
                held = d.p[i].copy()
            d.tgt_pos[i] = held
            d.use_pos[i] = True
            d.tgt_vel[i] = 0.0
            d.tgt_acc[i] = 0.0
            self.sp = None
            return
        self._apply_setpoint(now)

    def auto_disarm(self, now: float) -> None:
        if not self.armed or not self.landed() or self.ctl == "takeoff":
            return
        if self.mode == "LAND" or (self.ctl == "rtl" and self.rtl_phase == "done"):
            if self.took_off:
                self._disarm("landed")
                return
        delay = self.params["DISARM_DELAY"]
        since = max(self.arm_time, self.landed_since if self.landed_since is not None else now)
        if delay > 0 and now - since >= delay:
            self._disarm("auto disarm")


class PX4(Autopilot):
    """PX4 v1.15 multicopter rules (OFFBOARD stream check, COM_OF_LOSS_T, COM_DISARM_*)."""

    kind = "px4"
    mav_autopilot = mavlink.MAV_AUTOPILOT_PX4
    initial_mode = "LOITER"  # AUTO.LOITER ("Hold")
    modes = PX4_MODES
    SUPPORTED = ("MANUAL", "STABILIZED", "ALTCTL", "POSCTL", "LOITER", "TAKEOFF", "LAND", "RTL", "OFFBOARD")
    NEEDS_POSITION = ("POSCTL", "LOITER", "TAKEOFF", "LAND", "RTL", "OFFBOARD")
    NOT_ARMABLE = ("LAND", "RTL")

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.px4_takeoff_target: float | None = None

    def base_mode(self) -> int:
        flags = super().base_mode()
        if self.mode in ("POSCTL", "ALTCTL", "MANUAL", "STABILIZED"):
            flags |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in ("POSCTL", "LOITER", "TAKEOFF", "LAND", "RTL", "OFFBOARD"):
            flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.mode in ("LOITER", "TAKEOFF", "LAND", "RTL", "OFFBOARD"):
            flags |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        return flags

    def cruise_speed(self) -> float:
        return self.params["MPC_XY_CRUISE"]

    def climb_speed(self) -> float:
        return self.params["MPC_Z_V_AUTO_UP"]

    def descent_speed(self) -> float:
        return self.params["MPC_Z_V_AUTO_DN"]

    def takeoff_speed(self) -> float:
        return self.params["MPC_TKO_SPEED"]

    def land_speed_low(self) -> float:
        return self.params["MPC_LAND_SPEED"]

    def land_alt_low(self) -> float:
        return self.params["MPC_LAND_ALT1"]

    def rtl_alt(self) -> float:
        return self.params["RTL_RETURN_ALT"]

    def mode_allows_arming(self) -> bool:
        return self.mode not in self.NOT_ARMABLE

    def arm_failure_result(self) -> int:
        return TEMP_REJECTED

    def unknown_mode_result(self) -> int:
        return UNSUPPORTED

    def behaviour(self, name: str) -> str:
        return {"OFFBOARD": "offboard", "LAND": "land", "RTL": "rtl", "TAKEOFF": "takeoff"}.get(name, "hold")

    def cmd_do_set_mode(self, p: list[float], now: float) -> int:
        base = int(p[0])
        if not base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return UNSUPPORTED
        main, sub = int(p[1]), int(p[2])
        custom = (main << 16) | (sub << 24)
        name = next((k for k, v in self.modes.items() if v == custom), None)
        if name is None and sub == 0:
            # "AUTO" main mode without a sub mode: PX4 treats it as AUTO.MISSION; not simulated
            name = None
        if name is None:
            return UNSUPPORTED
        return self.request_mode(name, now)

    def stream_ok(self, now: float) -> bool:
        """Offboard setpoints are streaming above 2 Hz.

        The latest setpoint is at most 0.5 s old (one 2 Hz period) and, when several
        arrived in the last second, their mean interval is below 0.5 s. A single fresh
        setpoint passes, as on PX4 (MAVSDK's ``offboard.start()`` right after the first
        ``set_position_ned`` relies on it); a stale or slower stream is refused.
        """
        if not self.sp_times or now - self.sp_times[-1] > 0.5:
            return False
        recent = [t for t in self.sp_times if now - t <= 1.0]
        if len(recent) >= 2:
            return (recent[-1] - recent[0]) / (len(recent) - 1) < 0.5
        return True

    def request_mode(self, name: str, now: float) -> int:
        if name not in self.SUPPORTED:
            return UNSUPPORTED
        if name in self.NEEDS_POSITION and not self.ready(now):
            self.text(mavlink.MAV_SEVERITY_CRITICAL, "Switching to mode denied: no valid position estimate")
            return TEMP_REJECTED
        if name == "OFFBOARD" and not self.stream_ok(now):
            self.text(mavlink.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
            return TEMP_REJECTED
        if name == self.mode:
            return ACCEPTED
        if name == "TAKEOFF":
            self._set_mode("TAKEOFF")
            self._px4_takeoff(None)
            return ACCEPTED
        self._enter_mode(name, now)
        return ACCEPTED

    def _px4_takeoff(self, alt_amsl: float | None) -> None:
        home_alt = self.home[2]
        rel = self.params["MIS_TAKEOFF_ALT"] if alt_amsl is None or not math.isfinite(alt_amsl) else alt_amsl - home_alt
        self.px4_takeoff_target = max(rel, 1.0)
        if self.armed:
            self._start_takeoff(self.px4_takeoff_target)
        else:
            self._ground()

    def cmd_takeoff(self, p: list[float], now: float) -> int:
        # MAV_CMD_NAV_TAKEOFF -> AUTO.TAKEOFF; param7 is AMSL altitude (NaN: MIS_TAKEOFF_ALT)
        if not self.ready(now):
            return TEMP_REJECTED
        if not self.landed():
            return TEMP_REJECTED
        self._set_mode("TAKEOFF")
        self._px4_takeoff(p[6])
        return ACCEPTED

    def _arm(self, now: float) -> None:
        super()._arm(now)
        if self.mode == "TAKEOFF" and self.px4_takeoff_target is not None:
            self._start_takeoff(self.px4_takeoff_target)
        elif self.mode == "OFFBOARD":
            self.ctl = "track"
            self._limits(15.0, 6.0, 4.0)

    def takeoff_done(self, now: float) -> None:
        self._set_mode("LOITER")
        self._hold()

    def setpoint(self, sp: Setpoint, now: float) -> bool:
        self.counts["setpoints"] += 1
        self.sp_times.append(now)
        if sp.pos is None and sp.vel is None and sp.acc is None:
            self.counts["setpoints_ignored"] += 1
            return False
        self.sp = sp
        if self.mode != "OFFBOARD" or not self.armed:
            self.counts["setpoints_ignored"] += 1
            return False
        self.ctl = "track"
        self._limits(15.0, 6.0, 4.0)
        self._apply_setpoint(now)
        return True

    def track_update(self, now: float) -> None:
        if self.mode != "OFFBOARD":
            return
        last = self.sp_times[-1] if self.sp_times else -1e9
        if now - last > self.params["COM_OF_LOSS_T"]:
            # offboard loss failsafe; COM_OBL_RC_ACT without RC falls back to Hold (AUTO.LOITER)
            self.text(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe activated: offboard control lost, holding")
            self.sp = None
            self._set_mode("LOITER")
            self._hold()
            return
        if self.armed:
            self._apply_setpoint(now)

    def update(self, now: float, dt: float) -> None:
        if self.mode == "OFFBOARD" and self.ctl != "track":
            self.ctl = "track"
        super().update(now, dt)

    def auto_disarm(self, now: float) -> None:
        if not self.armed or not self.landed() or self.ctl == "takeoff":
            return
        since = self.landed_since if self.landed_since is not None else now
        if self.took_off:
            delay = self.params["COM_DISARM_LAND"]
            if delay > 0 and now - since >= delay:
                self._disarm("landing detected")
        else:
            delay = self.params["COM_DISARM_PRFLT"]
            if delay > 0 and now - self.arm_time >= delay:
                self._disarm("not taking off")


AUTOPILOTS: dict[str, type[Autopilot]] = {"ardupilot": ArduCopter, "px4": PX4}
