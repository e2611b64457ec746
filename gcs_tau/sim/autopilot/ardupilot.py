"""ArduPilot Copter's rules: GUIDED setpoints, GUID_TIMEOUT, DISARM_DELAY, MAV_RESULT_FAILED on refusals.

Sources (ArduCopter ``GCS_Mavlink.cpp``, ``mode_guided.cpp``, the dev docs' *Copter
Commands in Guided Mode*) are cited in ``docs/simulator.md``.
"""

from __future__ import annotations

import math
from typing import ClassVar

from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.modes import ARDUPILOT_MODES
from gcs_tau.sim.autopilot.base import (
    ACCEPTED,
    CAPABILITIES,
    FAILED,
    AutopilotModel,
    Setpoint,
    firmware_version,
)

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
    "SCR_ENABLE": (1, mavlink.MAV_PARAM_TYPE_INT8),  # the simulator plays the tau player (sim/playback.py); 0 to refuse it
}

GUIDED_TARGETS = {(True, False, False), (False, True, False), (False, False, True), (True, True, False),
                  (True, True, True), (False, True, True)}
"""(position, velocity, acceleration) combinations GUIDED follows; any other makes it stop."""


class ArduCopter(AutopilotModel):
    """ArduPilot Copter 4.5 rules (GUIDED, GUID_TIMEOUT, DISARM_DELAY, MAV_RESULT_FAILED on refusals)."""

    kind = "ardupilot"
    mav_autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    capabilities = CAPABILITIES | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    flight_sw_version = firmware_version(4, 5, 7)
    initial_mode = "STABILIZE"
    modes = ARDUPILOT_MODES
    PARAMS = ARDUPILOT_PARAMS
    SYSID_PARAM = "SYSID_THISMAV"
    SUPPORTED = ("STABILIZE", "ALT_HOLD", "LOITER", "POSHOLD", "GUIDED", "RTL", "LAND", "BRAKE")
    NEEDS_POSITION = ("LOITER", "POSHOLD", "GUIDED", "RTL", "BRAKE")
    NOT_ARMABLE = ("RTL", "LAND", "BRAKE", "AUTO", "SMART_RTL")
    ARM_REFUSED_RESULT = FAILED
    UNKNOWN_MODE_RESULT = FAILED
    SET_MODE_ACK_COMMAND = mavlink.MAVLINK_MSG_ID_SET_MODE  # ArduPilot acks SET_MODE with the message id
    GLOBAL_INT_ACCELERATION = False  # its GLOBAL_INT handler uses position/velocity only
    STREAMS_UNASKED = False
    """ArduCopter 4.6 SITL sends only its HEARTBEAT on a GCS link until asked (its stream rates SRn_* are 0 there):
    no SYSTEM_TIME or VFR_HUD unless requested."""
    ARMED_TEXT = "Arming motors"
    NO_POSITION_TEXT = "PreArm: Need Position Estimate"
    ARM_CHECK_TEXT = "Arm: Throttle too high"
    NOT_ARMABLE_TEXT = "Arm: Mode not armable"
    DISARM_IN_AIR_TEXT = "Disarm refused: vehicle in air"
    # ArduCopter 4.6 SITL, measured: GPS fix ~10 s after its first connection, EKF origin ~20 s,
    # LOCAL_POSITION_NED and arming at ~42 s (EKF3 on GPS); it holds within a few cm
    REAL_BOOT: ClassVar[dict[str, float]] = {"heartbeat": 1.8, "prearm": 24.3, "gps_fix": 10.0, "origin": 20.0, "global": 10.0, "local": 41.5, "armable": 41.5}
    ESTIMATE_WANDER = (0.02, 0.02, 0.01, 2.0)
    # at speed it lags its plan by ~0.24 m, then overshoots ~0.25 m ahead while slowing down: an
    # integrator wound up against the drag (docs/simulator.md)
    DRAG = 0.6
    VEL_I_XY = 2.0
    TAKEOFF_DELAY = 3.4
    HOVER_THROTTLE = 0.39
    """ArduCopter 4.6 SITL's MOT_THST_HOVER (``copter.parm``); its VFR_HUD.throttle is ``motors->get_throttle() * 100``,
    truncated to an integer percent."""
    SETPOINT_LAG = 0.01
    """Calibrated (s): ArduCopter 4.6 SITL was seen 0.041-0.043 s late (the summary's time lag, 45
    vehicle-flights of three benchmark runs), the simulated one acting at once 0.028-0.035 s, acting
    0.01 s late 0.045 s (crossing RMS 0.092 m against the real 0.086-0.090, its max 0.29 against
    0.27-0.30): what AC_PosControl's shaping of the commanded path adds, not modelled otherwise."""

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
        if (sp.pos is not None, sp.vel is not None, sp.acc is not None) not in GUIDED_TARGETS:
            # "input is not valid so stop": mode_guided.init() -> hold position here
            self.sp = None
            self.text(mavlink.MAV_SEVERITY_WARNING, "Guided: invalid type_mask, stopping")
            self._hold()
            self.ctl = "track"
            return False
        self.sp_history.append(sp)
        self._follow(sp, now)
        return True

    def extrapolates(self) -> bool:
        # AC_PosControl::input_pos_vel_accel_xy/_z "alters the pos and vel to be the kinematic
        # path based on accel": GUIDED's targets advance every loop until GUID_TIMEOUT
        return True

    def track_update(self, now: float) -> None:
        sp = self.sp
        if sp is None:
            return
        timeout = self.params["GUID_TIMEOUT"]
        if now - sp.t > timeout:
            # GUID_TIMEOUT: zero velocity/acceleration and hold the last position target
            d, i = self.dyn, self.i
            held, _ = sp.advanced(timeout)  # where the target had advanced to
            if held is None:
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
        landing_done = self.mode == "LAND" or (self.ctl == "rtl" and self.rtl_phase == "done")
        if landing_done and self.took_off:
            self._disarm("landed")
            return
        delay = self.params["DISARM_DELAY"]
        since = max(self.arm_time, self.landed_since if self.landed_since is not None else now)
        if delay > 0 and now - since >= delay:
            self._disarm("auto disarm")
