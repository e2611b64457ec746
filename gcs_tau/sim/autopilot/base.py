"""What every simulated autopilot shares: arming, modes, command dispatch, land/RTL/takeoff, setpoints.

One :class:`AutopilotModel` per simulated vehicle drives row ``i`` of the shared
:class:`~gcs_tau.sim.dynamics.FleetDynamics` (targets, limits, motors). Every time is
*sim time* in seconds (so ``--speedup`` scales every timeout). The endpoint calls
``command``, ``set_mode_message``, ``setpoint`` for received messages and ``update``
after every physics step; it reads ``heartbeat_fields``, ``landed_state`` and drains
``texts`` (STATUSTEXT) and ``changed`` (send a HEARTBEAT at once).

Each autopilot's own rules (mode tables, parameters, what it refuses and how it answers,
its failsafes) live in its subclass: :mod:`~gcs_tau.sim.autopilot.ardupilot`,
:mod:`~gcs_tau.sim.autopilot.px4`. Behaviour, with its sources: ``docs/simulator.md``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from gcs_tau.core import geo
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.modes import Autopilot
from gcs_tau.sim.dynamics import FleetDynamics

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMP_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FAILED = mavlink.MAV_RESULT_FAILED

ARM_FORCE_MAGIC = 2989.0
DISARM_FORCE_MAGIC = 21196.0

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

CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
"""AUTOPILOT_VERSION capabilities both autopilots report (each adds its parameter encoding)."""

BOOT_ITEMS = ("heartbeat", "gps_fix", "origin", "global", "local", "prearm", "armable")
"""What a booting vehicle gets: its first MAVLink (HEARTBEAT and telemetry), a 3D GPS fix
(GPS_RAW_INT), its EKF origin and home (GPS_GLOBAL_ORIGIN, HOME_POSITION), a global position
(GLOBAL_POSITION_INT), a local one (LOCAL_POSITION_NED), the pre-arm flag in SYS_STATUS
(``prearm``: ArduCopter 4.6 SITL reports it long before it can arm), arming and position modes
allowed (``armable``)."""

TRACK_LIMITS = (15.0, 6.0, 4.0)
"""Speed limits (horizontal, up, down; m/s) while following external setpoints."""


def firmware_version(major: int, minor: int, patch: int) -> int:
    """AUTOPILOT_VERSION ``flight_sw_version`` of an official release ``major.minor.patch``."""
    return (major << 24) | (minor << 16) | (patch << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL


@dataclass
class Setpoint:
    """A received position target in the vehicle's LOCAL_NED frame (None = field ignored).

    ``t`` sim time of arrival (s); ``pos`` (3,) m, ``vel`` (3,) m/s, ``acc`` (3,) m/s^2
    north/east/down from the EKF origin; ``yaw`` rad clockwise from north.
    """

    t: float
    pos: np.ndarray | None
    vel: np.ndarray | None
    acc: np.ndarray | None
    yaw: float | None

    def advanced(self, age: float) -> tuple[np.ndarray | None, np.ndarray]:
        """Position (None when ignored) and velocity ``age`` s along the setpoint's kinematic path:
        position advanced by velocity and acceleration, velocity by acceleration (ignored = 0)."""
        vel = self.vel if self.vel is not None else np.zeros(3)
        acc = self.acc if self.acc is not None else np.zeros(3)
        pos = None if self.pos is None else self.pos + vel * age + 0.5 * acc * age**2
        return pos, vel + acc * age


class AutopilotModel(ABC):
    """State machine shared by the simulated autopilots; subclasses set the rules.

    ``ctl`` is what the vehicle's controller does now: ``ground``, ``hold``, ``takeoff``,
    ``land``, ``rtl`` or ``track`` (follow external setpoints).
    """

    kind: ClassVar[Autopilot]
    mav_autopilot: ClassVar[int]
    """HEARTBEAT ``autopilot`` (MAV_AUTOPILOT_*)."""
    capabilities: ClassVar[int]
    """AUTOPILOT_VERSION ``capabilities``."""
    flight_sw_version: ClassVar[int]
    initial_mode: ClassVar[str]
    modes: ClassVar[dict[str, int]]
    """mode name -> HEARTBEAT custom_mode"""
    PARAMS: ClassVar[dict[str, tuple[float, int]]]
    """name -> (default, MAV_PARAM_TYPE)"""
    SYSID_PARAM: ClassVar[str]
    SUPPORTED: ClassVar[tuple[str, ...]]
    NEEDS_POSITION: ClassVar[tuple[str, ...]]
    NOT_ARMABLE: ClassVar[tuple[str, ...]]
    ARM_REFUSED_RESULT: ClassVar[int]
    """COMMAND_ACK result of a refused arm or disarm."""
    UNKNOWN_MODE_RESULT: ClassVar[int]
    """COMMAND_ACK result of a SET_MODE to a custom_mode the autopilot does not know."""
    SET_MODE_ACK_COMMAND: ClassVar[int]
    """``command`` of the COMMAND_ACK answering a SET_MODE message."""
    GLOBAL_INT_ACCELERATION: ClassVar[bool]
    """Whether SET_POSITION_TARGET_GLOBAL_INT's acceleration is used."""
    STREAMS_UNASKED: ClassVar[bool] = True
    """It streams :data:`gcs_tau.sim.telemetry.DEFAULT_RATES_HZ` before any request; False: only its HEARTBEAT
    until a stream is asked for (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM)."""
    EXTRA_RATES_HZ: ClassVar[dict[str, float]] = {}
    """Default streams beyond :data:`gcs_tau.sim.telemetry.DEFAULT_RATES_HZ` (message name -> Hz, sim time)."""
    ARMED_TEXT: ClassVar[str]
    NO_POSITION_TEXT: ClassVar[str]
    ARM_CHECK_TEXT: ClassVar[str]
    """STATUSTEXT of an arm-time check failing (``refuse_arm``): one the pre-arm checks do not cover."""
    NOT_ARMABLE_TEXT: ClassVar[str]
    """STATUSTEXT when the mode forbids arming; ``{mode}`` is the mode name."""
    DISARM_IN_AIR_TEXT: ClassVar[str]
    REAL_BOOT: ClassVar[dict[str, float]]
    """Sim s from power-on to each :data:`BOOT_ITEMS` on the real stack (measured with
    ``benchmarks/bench_sim_vs_real.py``): the calibrated boot sequence."""
    ESTIMATE_WANDER: ClassVar[tuple[float, float, float, float]]
    """Calibrated: the position estimate's error as a Gauss-Markov process, (sigma north, east,
    down m, correlation time s), added to every reported position (the controller holds the truth)."""
    ESTIMATE_SETTLE: ClassVar[tuple[float, float]] = (0.0, 1.0)
    """Calibrated: (gain, time constant s) of the wander's excess before and after the first takeoff since
    power-on: :attr:`ESTIMATE_WANDER`'s sigmas times ``1 + gain`` until then, times
    ``1 + gain * exp(-s since / time constant)`` after (:meth:`wander_scale`)."""
    DRAG: ClassVar[float]
    """Calibrated: the linear drag per unit mass (1/s) the vehicle's position controller has to overcome."""
    VEL_I_XY: ClassVar[float | None] = None
    """Calibrated: the horizontal velocity integrator gain (1/s^2), None for ``DynamicsParams.ki_vel_xy``. With
    :attr:`DRAG` it sets how far the vehicle lags its plan at speed and overshoots it while slowing down."""
    TAKEOFF_DELAY: ClassVar[float]
    """Calibrated: sim s from a takeoff to the climb at the takeoff speed (ArduCopter's spool-up and
    takeoff run, PX4's MPC_TKO_RAMP_T velocity ramp), modelled as a delay on the ground."""
    HOVER_THROTTLE: ClassVar[float] = 0.5
    """VFR_HUD.throttle at hover (0-1): the throttle sent is this times the thrust over the weight (the position
    controllers scale their throttle on the hover throttle; the tilt boost is in the thrust's magnitude)."""
    SETPOINT_LAG: ClassVar[float] = 0.0
    """Calibrated: s from a setpoint's arrival to the controller acting on it (:meth:`acted_setpoint`;
    0: at once, as the default simulator)."""

    def __init__(self, i: int, dyn: FleetDynamics, sysid: int, spawn: tuple[float, float, float],
                 heading: float = 0.0, refuse_arm: bool = False, ready_time: float = 1.0, calibrated: bool = False,
                 refuse_arm_times: int = 0) -> None:
        self.i = i
        self.dyn = dyn
        self.sysid = sysid
        self.home = spawn  # (lat, lon, alt AMSL): home and EKF origin are the spawn point
        self.ekf_origin = spawn
        self.refuse_arm = refuse_arm
        self.arm_refusals_left = refuse_arm_times
        """Arming attempts still to refuse as ``refuse_arm`` does (then arming works)."""
        self.calibrated = calibrated
        self.boot = dict(self.REAL_BOOT) if calibrated else {**dict.fromkeys(BOOT_ITEMS, float(ready_time)), "heartbeat": 0.0}
        """sim s at which each of :data:`BOOT_ITEMS` becomes available"""
        self.ready_time = self.boot["armable"]
        if calibrated:
            dyn.c_drag[i] = self.DRAG
            if self.VEL_I_XY is not None:
                dyn.ki_vel_xy[i] = self.VEL_I_XY
        self.mode = self.initial_mode
        self.armed = False
        self.changed = True
        self.texts: deque[tuple[int, str]] = deque(maxlen=32)
        self.ctl = "ground"
        self.sp: Setpoint | None = None
        self.sp_times: deque[float] = deque(maxlen=16)
        self.sp_history: deque[Setpoint] = deque(maxlen=16)
        """the setpoints received lately, oldest first (:meth:`acted_setpoint`)"""
        self.arm_time = 0.0
        self.landed_since: float | None = 0.0
        self.took_off = False
        self.first_airborne: float | None = None
        """sim s at which the vehicle first left the ground since power-on (None: not yet)"""
        self.rtl_phase = ""
        self.consumed_mah = 0.0
        self.counts = {"setpoints": 0, "setpoints_ignored": 0, "commands": 0}
        self.param_types = {k: t for k, (_v, t) in self.PARAMS.items()}
        self.params = {k: float(v) for k, (v, _t) in self.PARAMS.items()}
        self.params[self.SYSID_PARAM] = float(sysid)
        dyn.yaw[i] = heading
        dyn.tgt_yaw[i] = heading
        self._ground()

    # ------------------------------------------------------------------ helpers
    def has(self, item: str, now: float) -> bool:
        """Whether boot item ``item`` (:data:`BOOT_ITEMS`) is available at sim time ``now``."""
        return now >= self.boot[item]

    def ready(self, now: float) -> bool:
        """GPS 3D fix and EKF position estimate available: armable, position modes allowed."""
        return now >= self.ready_time

    def text(self, severity: int, msg: str) -> None:
        self.texts.append((severity, msg[:50]))

    def _set_mode(self, name: str) -> None:
        if name != self.mode:
            self.mode = name
            self.changed = True

    def _ground(self) -> None:
        self.dyn.hold_here(self.i)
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
        self.text(mavlink.MAV_SEVERITY_INFO, self.ARMED_TEXT)
        if self.ctl != "track":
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

    def wander_scale(self, now: float) -> float:
        """The factor on :attr:`ESTIMATE_WANDER`'s sigmas at sim time ``now`` (:attr:`ESTIMATE_SETTLE`):
        PX4 SIH's estimate wanders most on the ground and in the first ~25 s of its first flight."""
        gain, tau = self.ESTIMATE_SETTLE
        if self.first_airborne is None:
            return 1.0 + gain
        return 1.0 + gain * math.exp(-max(0.0, now - self.first_airborne) / tau)

    def altitude(self) -> float:
        """Height above home (m)."""
        return float(-self.dyn.p[self.i, 2])

    # ------------------------------------------------------------------ speeds (m/s) and heights (m)
    @abstractmethod
    def cruise_speed(self) -> float: ...

    @abstractmethod
    def climb_speed(self) -> float: ...

    @abstractmethod
    def descent_speed(self) -> float: ...

    @abstractmethod
    def takeoff_speed(self) -> float: ...

    @abstractmethod
    def land_speed_low(self) -> float:
        """Final descent speed, below :meth:`land_alt_low`."""

    @abstractmethod
    def land_alt_low(self) -> float: ...

    @abstractmethod
    def rtl_alt(self) -> float: ...

    # ------------------------------------------------------------------ telemetry fields
    def base_mode(self) -> int:
        flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def custom_mode(self) -> int:
        return self.modes[self.mode]

    @abstractmethod
    def system_status(self, now: float) -> int:
        """HEARTBEAT ``system_status`` (MAV_STATE_*)."""

    def heartbeat_fields(self, now: float) -> tuple[int, int, int, int, int]:
        """(type, autopilot, base_mode, custom_mode, system_status) of HEARTBEAT."""
        return (mavlink.MAV_TYPE_QUADROTOR, self.mav_autopilot, self.base_mode(), self.custom_mode(),
                self.system_status(now))

    def landed_state(self) -> int:
        if self.landed():
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.ctl == "takeoff":
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if self.ctl == "land" or self.rtl_phase == "land":
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def sensors_health(self, now: float) -> int:
        health = SENSORS if self.ready(now) else SENSORS & ~(mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_AHRS)
        if self.has("prearm", now):  # ``refuse_arm`` fails an arm-time check only: the pre-arm checks pass
            health |= PREARM
        return health

    def battery(self) -> tuple[float, float, int]:
        """(voltage V, current A, remaining %)."""
        cap = 5000.0
        frac = max(0.0, 1.0 - self.consumed_mah / cap)
        current = 0.5 + (15.0 * float(self.dyn.thrust[self.i]) / 9.80665 if self.armed else 0.0)
        volt = 4 * (3.5 + 0.7 * frac) - 0.01 * current
        return volt, current, round(100 * frac)

    def param_encode(self, name: str) -> float:
        """The float carried in PARAM_VALUE for parameter ``name`` (the value itself, C cast)."""
        return float(self.params[name])

    def param_decode(self, name: str, raw: float) -> float:
        """The value of parameter ``name`` carried as ``raw`` in PARAM_SET."""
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
        if not self.ready(now):
            return self.NO_POSITION_TEXT
        if self.refuse_arm or self.arm_refusals_left > 0:
            return self.ARM_CHECK_TEXT
        if self.mode in self.NOT_ARMABLE:
            return self.NOT_ARMABLE_TEXT.format(mode=self.mode)
        return None

    def cmd_arm(self, now: float, force: bool) -> int:
        if self.armed:
            return ACCEPTED
        why = self.arm_refusal(now)
        if why is not None and not (force and self.ready(now) and not self.refuse_arm):
            self.text(mavlink.MAV_SEVERITY_CRITICAL, why)
            if why == self.ARM_CHECK_TEXT and self.arm_refusals_left > 0:
                self.arm_refusals_left -= 1
            return self.ARM_REFUSED_RESULT
        self._arm(now)
        return ACCEPTED

    def cmd_disarm(self, now: float, force: bool) -> int:
        if not self.armed:
            return ACCEPTED
        if not self.landed() and not force:
            self.text(mavlink.MAV_SEVERITY_CRITICAL, self.DISARM_IN_AIR_TEXT)
            return self.ARM_REFUSED_RESULT
        self._disarm("commanded")
        return ACCEPTED

    @abstractmethod
    def cmd_do_set_mode(self, p: list[float], now: float) -> int:
        """MAV_CMD_DO_SET_MODE with params ``p``; returns MAV_RESULT."""

    def set_mode_message(self, base_mode: int, custom_mode: int, now: float) -> int:
        """SET_MODE message (custom_mode as in HEARTBEAT)."""
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return UNSUPPORTED
        name = next((k for k, v in self.modes.items() if v == custom_mode), None)
        if name is None:
            return self.UNKNOWN_MODE_RESULT
        return self.request_mode(name, now)

    @abstractmethod
    def request_mode(self, name: str, now: float) -> int:
        """Switch to mode ``name`` if the rules allow it; returns MAV_RESULT."""

    @abstractmethod
    def cmd_takeoff(self, p: list[float], now: float) -> int:
        """MAV_CMD_NAV_TAKEOFF with params ``p``; returns MAV_RESULT."""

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

    @abstractmethod
    def behaviour(self, name: str) -> str:
        """hold | land | rtl | offboard | takeoff for a mode name."""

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
        speed = self.land_speed_low() if self.altitude() < self.land_alt_low() else self.descent_speed()
        self.dyn.tgt_vel[self.i] = (0.0, 0.0, speed)
        self._limits(self.cruise_speed(), self.climb_speed(), max(speed, 0.1))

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
        self._limits(*TRACK_LIMITS)
        if self.sp is None or self.landed():
            self.dyn.hold_here(self.i)

    def _start_takeoff(self, alt_rel: float) -> None:
        d, i = self.dyn, self.i
        d.hold_here(i)
        self.takeoff_alt = alt_rel
        self.takeoff_since: float | None = None
        if not self.calibrated:
            d.tgt_pos[i, 2] = -alt_rel
        self._limits(self.cruise_speed(), self.takeoff_speed(), self.descent_speed())
        self.ctl = "takeoff"

    # ------------------------------------------------------------------ setpoints
    @abstractmethod
    def setpoint(self, sp: Setpoint, now: float) -> bool:
        """A SET_POSITION_TARGET_* converted to LOCAL_NED; True if it is followed."""

    def _follow(self, sp: Setpoint, now: float) -> None:
        """Track ``sp`` from now on."""
        self.sp = sp
        self.ctl = "track"
        self._limits(*TRACK_LIMITS)
        self._apply_setpoint(now)

    def _apply_setpoint(self, now: float) -> None:
        """Write the setpoint acted on (:meth:`acted_setpoint`; extrapolated to :data:`SETPOINT_LAG`
        s before ``now`` when :meth:`extrapolates`) into the dynamics targets."""
        sp = self.acted_setpoint(now)
        d, i = self.dyn, self.i
        if sp is None:
            return
        pos, vel = sp.advanced(max(0.0, now - self._setpoint_lag() - sp.t) if self.extrapolates() else 0.0)
        if pos is not None:
            d.tgt_pos[i] = pos
            d.use_pos[i] = True
        else:
            d.use_pos[i] = False
        d.tgt_vel[i] = vel
        d.tgt_acc[i] = sp.acc if sp.acc is not None else 0.0
        if sp.yaw is not None:
            d.tgt_yaw[i] = sp.yaw

    def _setpoint_lag(self) -> float:
        return self.SETPOINT_LAG if self.calibrated else 0.0

    def acted_setpoint(self, now: float) -> Setpoint | None:
        """The setpoint the controller acts on at sim time ``now``: the latest one received;
        calibrated, the latest received :attr:`SETPOINT_LAG` s ago or earlier (the oldest one kept
        while none is that old). None while there is no current setpoint."""
        lag = self._setpoint_lag()
        if lag <= 0 or self.sp is None or not self.sp_history:
            return self.sp
        acted = self.sp_history[0]
        for sp in self.sp_history:
            if sp.t > now - lag:
                break
            acted = sp
        return acted

    def extrapolates(self) -> bool:
        """Whether the targets follow the setpoint's kinematic path between setpoints: position
        advanced by its velocity and acceleration, velocity by its acceleration."""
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
            if self.first_airborne is None:
                self.first_airborne = now
        elif self.landed_since is None:
            self.landed_since = now
        if self.ctl == "takeoff":
            if self.calibrated:  # the climb starts TAKEOFF_DELAY after the takeoff
                self.takeoff_since = now if self.takeoff_since is None else self.takeoff_since
                if now - self.takeoff_since >= self.TAKEOFF_DELAY:
                    d.tgt_pos[i, 2] = -self.takeoff_alt
            if d.p[i, 2] <= -self.takeoff_alt + 0.1:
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
                self._update_land_speed()

    def takeoff_done(self, now: float) -> None:
        self._hold()

    @abstractmethod
    def track_update(self, now: float) -> None:
        """Follow (or time out) the current setpoint; called every step while ``ctl == "track"``."""

    @abstractmethod
    def auto_disarm(self, now: float) -> None:
        """Disarm on the ground when the autopilot's rules say so; called every step."""

    # ------------------------------------------------------------------ frames
    def global_to_local(self, lat: float, lon: float, alt_amsl: float) -> np.ndarray:
        """A geodetic point as LOCAL_NED metres relative to this vehicle's EKF origin."""
        return geo.geodetic_to_local(lat, lon, alt_amsl, self.ekf_origin, "ned")

    def local_to_global(self, ned: np.ndarray) -> tuple[float, float, float]:
        """LOCAL_NED metres from the EKF origin -> (lat deg, lon deg, alt m AMSL)."""
        la, lo, al = geo.local_to_geodetic(ned, self.ekf_origin, "ned")
        return float(la), float(lo), float(al)

