"""PX4 multicopter's rules: the OFFBOARD stream check, COM_OF_LOSS_T, COM_DISARM_*, TEMPORARILY_REJECTED refusals.

Sources (PX4 docs *Offboard Mode*, *Land Mode*, ``px4_custom_mode.h``) are cited in
``docs/simulator.md``.
"""

from __future__ import annotations

import math
import struct
from typing import ClassVar

from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.modes import PX4_MODES
from gcs_tau.sim.autopilot.base import (
    ACCEPTED,
    CAPABILITIES,
    PREARM,
    TEMP_REJECTED,
    TRACK_LIMITS,
    UNSUPPORTED,
    AutopilotModel,
    Setpoint,
    firmware_version,
)
from gcs_tau.sim.dynamics import FleetDynamics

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


class PX4(AutopilotModel):
    """PX4 v1.15 multicopter rules (OFFBOARD stream check, COM_OF_LOSS_T, COM_DISARM_*)."""

    kind = "px4"
    mav_autopilot = mavlink.MAV_AUTOPILOT_PX4
    capabilities = CAPABILITIES | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    flight_sw_version = firmware_version(1, 15, 0)
    initial_mode = "LOITER"  # AUTO.LOITER ("Hold")
    modes = PX4_MODES
    PARAMS = PX4_PARAMS
    SYSID_PARAM = "MAV_SYS_ID"
    SUPPORTED = ("MANUAL", "STABILIZED", "ALTCTL", "POSCTL", "LOITER", "TAKEOFF", "LAND", "RTL", "OFFBOARD")
    NEEDS_POSITION = ("POSCTL", "LOITER", "TAKEOFF", "LAND", "RTL", "OFFBOARD")
    NOT_ARMABLE = ("LAND", "RTL")
    ARM_REFUSED_RESULT = TEMP_REJECTED
    UNKNOWN_MODE_RESULT = UNSUPPORTED
    SET_MODE_ACK_COMMAND = mavlink.MAV_CMD_DO_SET_MODE  # PX4 answers SET_MODE as DO_SET_MODE
    GLOBAL_INT_ACCELERATION = True
    ARMED_TEXT = "Armed by external command"
    NO_POSITION_TEXT = "Preflight Fail: No valid position estimate"
    ARM_CHECK_TEXT = "Arming denied: throttle above center"
    NOT_ARMABLE_TEXT = "Arming denied: {mode} mode not armable"
    DISARM_IN_AIR_TEXT = "Disarming denied: not landed"
    # PX4 1.15 SIH, measured: local position and a GPS fix within ~2 s of start, a global position
    # and arming after ~25-32 s; with PX4's default EKF2 noise settings its estimate wanders
    # (worst on the body y axis, east when facing north, SIH's noisiest accelerometer axis), by
    # ~0.35 m RMS horizontally, ~1.3x that in the first 25 s of the first flight after power-on
    # (measured over 48 vehicle-flights of the suite and the benchmark, 0.29-0.39 m run to run)
    REAL_BOOT: ClassVar[dict[str, float]] = {"heartbeat": 1.7, "prearm": 36.0, "gps_fix": 1.0, "origin": 1.7, "global": 34.0, "local": 0.9, "armable": 36.0}
    ESTIMATE_WANDER = (0.19, 0.29, 0.10, 5.0)
    ESTIMATE_SETTLE = (0.75, 15.0)
    EXTRA_RATES_HZ: ClassVar[dict[str, float]] = {"ODOMETRY": 30.0, "HIGHRES_IMU": 50.0, "ATTITUDE_QUATERNION": 50.0,
                                                   "ATTITUDE": 100.0, "GLOBAL_POSITION_INT": 50.0, "LOCAL_POSITION_NED": 30.0,
                                                   "HOME_POSITION": 0.5, "MISSION_CURRENT": 1.0}
    """The bulk of PX4 1.15's offboard link (``mavlink start -m onboard``): ~14 kB/s unasked, as the real SIH; and
    HOME_POSITION and MISSION_CURRENT, which the real one keeps sending once the rest is turned down (the budget's
    ``unrequested_hz``)."""
    SETPOINT_LAG: ClassVar[float] = 0.015
    """Calibrated: s from a setpoint's arrival to the controller acting on it. PX4 1.15 SIH's estimate
    followed its own echoed target (POSITION_TARGET_LOCAL_NED, both on its clock) 0.045 s late on
    average over 15 vehicle-crossings (-0.16..+0.19 s each). The ground station saw it 0.050 s late
    (the summary's time lag, 165 vehicle-flights of ten runs of the benchmark's crossing), 0.041 s
    with PX4 raised to nice -5 as the tests and the benchmark run it (96); acting 0.03 s late, the
    simulated PX4 was seen 0.063 s late (180): one figure's standard error is ~0.02 s per 30
    vehicle-flights, so it is fitted pooled (docs/simulator.md)."""
    DRAG = 0.05
    TAKEOFF_DELAY = 4.2

    def __init__(self, i: int, dyn: FleetDynamics, sysid: int, spawn: tuple[float, float, float],
                 heading: float = 0.0, refuse_arm: bool = False, ready_time: float = 1.0, calibrated: bool = False,
                 refuse_arm_times: int = 0) -> None:
        super().__init__(i, dyn, sysid, spawn, heading=heading, refuse_arm=refuse_arm, ready_time=ready_time, calibrated=calibrated,
                         refuse_arm_times=refuse_arm_times)
        self.px4_takeoff_target: float | None = None
        """AUTO.TAKEOFF height above home (m), set by NAV_TAKEOFF or the TAKEOFF mode."""
        self.mode_before_land: str | None = None
        """The mode a landing (AUTO.LAND, or the offboard-loss failsafe) started from: PX4 1.15
        reports it again once the vehicle disarmed on the ground (measured on PX4 SIH)."""

    def base_mode(self) -> int:
        flags = super().base_mode()
        if self.mode in ("POSCTL", "ALTCTL", "MANUAL", "STABILIZED"):
            flags |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in ("POSCTL", "LOITER", "TAKEOFF", "LAND", "RTL", "OFFBOARD"):
            flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.mode in ("LOITER", "TAKEOFF", "LAND", "RTL", "OFFBOARD"):
            flags |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        return flags

    def system_status(self, now: float) -> int:
        if not self.ready(now):
            return mavlink.MAV_STATE_BOOT
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    def param_encode(self, name: str) -> float:
        """INT32 parameters travel bytewise in PARAM_VALUE's float (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)."""
        if self.param_types[name] == mavlink.MAV_PARAM_TYPE_INT32:
            return float(struct.unpack("<f", struct.pack("<i", int(self.params[name])))[0])
        return super().param_encode(name)

    def param_decode(self, name: str, raw: float) -> float:
        if self.param_types[name] == mavlink.MAV_PARAM_TYPE_INT32:
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return super().param_decode(name, raw)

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

    def behaviour(self, name: str) -> str:
        return {"OFFBOARD": "offboard", "LAND": "land", "RTL": "rtl", "TAKEOFF": "takeoff"}.get(name, "hold")

    def cmd_do_set_mode(self, p: list[float], now: float) -> int:
        # param2 main mode, param3 sub mode; custom_mode = main << 16 | sub << 24. The "AUTO" main
        # mode without a sub mode (AUTO.MISSION on PX4) is not simulated: UNSUPPORTED.
        return self.set_mode_message(int(p[0]), (int(p[1]) << 16) | (int(p[2]) << 24), now)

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
            self._limits(*TRACK_LIMITS)

    def arm_refusal(self, now: float) -> str | None:
        if self.mode == "OFFBOARD" and not self.stream_ok(now):
            return "Arming denied: Resolve system health failures first"  # OFFBOARD without its setpoint stream
        return super().arm_refusal(now)

    def sensors_health(self, now: float) -> int:
        health = super().sensors_health(now)
        if self.mode == "OFFBOARD" and not self.armed and not self.stream_ok(now):
            health &= ~PREARM  # its arming checks fail in OFFBOARD without a stream, as PX4 1.15 reports them
        return health

    def _enter_mode(self, name: str, now: float) -> None:
        if name == "LAND" and self.mode != "LAND" and self.armed:
            self.mode_before_land = self.mode
        super()._enter_mode(name, now)

    def takeoff_done(self, now: float) -> None:
        self._set_mode("LOITER")
        self._hold()

    def setpoint(self, sp: Setpoint, now: float) -> bool:
        self.counts["setpoints"] += 1
        self.sp_times.append(now)
        if sp.pos is None and sp.vel is None and sp.acc is None:
            self.counts["setpoints_ignored"] += 1
            return False
        self.sp_history.append(sp)
        self.sp = sp  # kept outside OFFBOARD too: it is the target once OFFBOARD starts
        if self.mode != "OFFBOARD" or not self.armed:
            self.counts["setpoints_ignored"] += 1
            return False
        self._follow(sp, now)
        return True

    def track_update(self, now: float) -> None:
        if self.mode != "OFFBOARD" or not self.armed:
            return  # disarmed in OFFBOARD (after a landing from it): it sits there, no failsafe
        last = self.sp_times[-1] if self.sp_times else -1e9
        if now - last > self.params["COM_OF_LOSS_T"]:
            # offboard loss failsafe, as PX4 1.15 SIH does it: COM_OBL_RC_ACT 0 is Position mode, and
            # with no RC (a SITL, COM_RC_IN_MODE 1) the vehicle descends in it, lands and disarms
            self.text(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe activated")
            self.sp = None
            self.mode_before_land = self.mode
            self._set_mode("POSCTL")
            self._start_land()
            return
        if self.armed:
            self._apply_setpoint(now)

    def update(self, now: float, dt: float) -> None:
        if self.mode == "OFFBOARD" and self.ctl != "track" and self.armed:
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
                if self.mode_before_land is not None:
                    self._set_mode(self.mode_before_land)
                    self.mode_before_land = None
        else:
            delay = self.params["COM_DISARM_PRFLT"]
            if delay > 0 and now - self.arm_time >= delay:
                self._disarm("not taking off")
