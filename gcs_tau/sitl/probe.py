"""A small pymavlink client of one real vehicle, for use between flights (never during one:
ArduCopter's MAVLink port takes one client at a time, PX4's offboard port is bound by the ground
station): where it stands once its estimate settled, whether its pre-arm checks and PX4 SIH's
simulated sensors are healthy, landing and disarming it. Positions are ENU m at the probe's origin.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from gcs_tau.core import geo
from gcs_tau.flight.checks import in_termination
from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.mavlink.modes import autopilot_of
from gcs_tau.mavlink.state import VehicleState, unhealthy_sensors
from gcs_tau.sitl.stacks import RealStack

M = mavlink
BOOTED = 150.0
"""s after its start from which a stack counts as booted (ArduCopter is ready ~42 s after its first
client, PX4 SIH ~25-40 s after start, both later on a busy machine)."""
FIX_WAIT = 30.0
"""s a booted stack gets for its 3D fix and pre-arm checks between flights: a PX4 SIH starved
during a flight once sent no fix for 90 s after, and was power-cycled (:meth:`gcs_tau.sitl.fleet.RealFleet.settle`)."""
TERMINATION_WAIT = 20.0
"""s a vehicle in flight termination is given to leave it before it is power-cycled."""
STILL_WINDOW = 3.0
"""s: how long a PX4 SIH estimate must stand still before a mission is built from it."""
STILL_SPREAD = 0.5
"""m: the horizontal spread it stands still within (a mission start may be 2 m off; its hold wander is 0.1-0.5 m)."""


SIH_SENSORS = ("compass", "barometer", "battery")
"""The sensors PX4 SIH simulates at a low priority (``sensor_mag_sim``, ``sensor_baro_sim``,
``battery_simulator``; names of :data:`gcs_tau.mavlink.state.SENSOR_NAMES`). Measured once in a quiet
run of ``benchmarks/bench_sim_vs_real.py`` (and beside two CPU hogs): 1 s after "Disarmed by
landing", one vehicle said "BARO #0 failed: TIMEOUT!" and "MAG #0 failed: TIMEOUT!", stopped
sending BATTERY_STATUS, and its pre-arm checks kept failing for minutes, until it was
power-cycled."""


def sih_sensors_failing(sys_status: Any) -> list[str]:
    """Which of :data:`SIH_SENSORS` a SYS_STATUS reports present and enabled but unhealthy."""
    bad = unhealthy_sensors(sys_status.onboard_control_sensors_present, sys_status.onboard_control_sensors_enabled,
                            sys_status.onboard_control_sensors_health)
    return [name for name in bad if name in SIH_SENSORS]


class Probe:
    """A pymavlink connection to one real vehicle, for use between flights."""

    def __init__(self, stack: RealStack, origin: tuple[float, float, float], timeout: float = 20.0, port: str = "mavlink") -> None:
        """``origin``: lat, lon (deg), alt (m AMSL) of the ENU frame positions are given in; ``port``:
        ArduCopter's ``mavlink`` (SERIAL0, the ground station's) or ``serial1`` (a second MAVLink
        port, usable while gcs-tau flies on the first)."""
        self.stack = stack
        self.origin = origin
        url = stack.connection if port == "mavlink" else f"tcp:127.0.0.1:{stack.ports[port]}"
        self.conn = mavutil.mavlink_connection(url, source_system=250, source_component=190, autoreconnect=False)
        self.sysid = stack.sysid
        self._hb = 0.0
        try:
            self.heartbeat()
            hb = self.wait("HEARTBEAT", lambda m: m.get_srcSystem() == self.sysid, timeout)
        except BaseException:
            self.conn.close()  # the port is free for whoever tries next (PX4's offboard port is bound here)
            raise
        self.last_hb = hb
        for msg_id in (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_SYS_STATUS):
            self.conn.mav.command_long_send(self.sysid, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 2e5, 0, 0, 0, 0, 0)

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Probe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def heartbeat(self) -> None:
        if time.monotonic() - self._hb >= 1.0:
            self._hb = time.monotonic()
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)

    def wait(self, mtype: str | Sequence[str], pred: Any = None, timeout: float = 10.0) -> Any:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.heartbeat()
            m = self.conn.recv_match(type=mtype, blocking=True, timeout=0.2)
            if m is None or m.get_srcSystem() != self.sysid:
                continue
            if m.get_type() == "HEARTBEAT":
                if m.get_srcComponent() != 1:
                    continue
                self.last_hb = m
            if pred is None or pred(m):
                return m
        raise AssertionError(f"{self.stack.name}: no {mtype} within {timeout:g} s")

    @staticmethod
    def terminated(hb: Any) -> bool:
        """True when a HEARTBEAT says its vehicle is in flight termination
        (:func:`gcs_tau.flight.checks.in_termination`)."""
        st = VehicleState(autopilot=autopilot_of(hb.autopilot), last_heartbeat=0.0, custom_mode=hb.custom_mode,
                          system_status=hb.system_status)
        return in_termination(st)

    def armed(self) -> bool:
        return bool(self.wait("HEARTBEAT").base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def battery(self, timeout: float = 5.0) -> int | None:
        """Battery remaining (%) of its SYS_STATUS; None when it does not say (-1)."""
        left = int(self.wait("SYS_STATUS", None, timeout).battery_remaining)
        return left if left >= 0 else None

    def mode(self) -> str:
        return str(mavutil.mode_string_v10(self.wait("HEARTBEAT")))

    def position(self, timeout: float = 90.0, *, settled: bool = True) -> np.ndarray:
        """Where the vehicle is (3,), mission ENU m, from GLOBAL_POSITION_INT, once it has one (a
        booting vehicle sends none, or lat = lon = 0, until its estimate uses GPS); ``settled``:
        also once its pre-arm checks pass (the estimate converged: PX4 SIH's first global
        positions jump by metres), and for PX4 its simulated sensors healthy (:data:`SIH_SENSORS`:
        AssertionError when they stay failing, so :meth:`gcs_tau.sitl.fleet.RealFleet.settle` power-cycles the
        vehicle). A stack booted :data:`BOOTED` s ago gets at most
        :data:`FIX_WAIT` s for its fix and pre-arm checks (one that lost them is not booting)."""
        if settled:
            fix_wait = timeout if time.monotonic() - self.stack.started < BOOTED else min(timeout, FIX_WAIT)
            self.wait("GPS_RAW_INT", lambda m: m.fix_type >= 3, fix_wait)
            prearm = M.MAV_SYS_STATUS_PREARM_CHECK
            self.wait("SYS_STATUS", lambda m: m.onboard_control_sensors_health & prearm or not m.onboard_control_sensors_present & prearm,
                      fix_wait)
            if self.stack.kind == "px4":
                try:
                    self.wait("SYS_STATUS", lambda m: not sih_sensors_failing(m), fix_wait)
                except AssertionError:
                    raise AssertionError(f"{self.stack.name}: its simulated sensors stopped (SYS_STATUS: "
                                         f"{', '.join(sih_sensors_failing(self.conn.messages['SYS_STATUS']))} unhealthy)") from None
        m = self.wait("GLOBAL_POSITION_INT", lambda m: m.lat != 0 or m.lon != 0, timeout)
        pos = self._local(m)
        if settled and self.stack.kind == "px4":
            pos = self.still_position(timeout)
        return pos

    def _local(self, m: Any) -> np.ndarray:
        return np.asarray(geo.geodetic_to_local(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, self.origin, "enu"), float)

    def still_position(self, timeout: float = 90.0) -> np.ndarray:
        """The mean position (3,) of :data:`STILL_WINDOW` s of GLOBAL_POSITION_INT once every one of
        them is within :data:`STILL_SPREAD` m (horizontally) of their mean. PX4 SIH's estimate keeps
        moving by metres for tens of seconds after its pre-arm checks pass (and after EKF2 parameters
        change): a mission built from it then had its vehicles 2.25 m from their starts."""
        deadline = time.monotonic() + timeout
        recent: list[tuple[float, np.ndarray]] = []
        while time.monotonic() < deadline:
            m = self.wait("GLOBAL_POSITION_INT", lambda m: m.lat != 0 or m.lon != 0, max(0.1, deadline - time.monotonic()))
            now = time.monotonic()
            recent = [(t, p) for t, p in recent if t >= now - STILL_WINDOW] + [(now, self._local(m))]
            pts = np.array([p for _, p in recent])
            if now - recent[0][0] >= 0.9 * STILL_WINDOW:
                mean = pts.mean(axis=0)
                if float(np.linalg.norm(pts[:, :2] - mean[:2], axis=1).max()) <= STILL_SPREAD:
                    return np.asarray(mean)
        raise AssertionError(f"{self.stack.name}: its position estimate did not stand still within {timeout:g} s")

    def land(self, timeout: float = 90.0) -> None:
        """LAND (ArduCopter) / AUTO.LAND (PX4) and wait until it disarmed on the ground; then PX4
        back to AUTO.LOITER (where it arms again)."""
        if self.armed():
            px4 = self.stack.kind == "px4"
            deadline = time.monotonic() + timeout
            sent = 0.0
            while self.armed():
                if time.monotonic() > deadline:
                    raise AssertionError(f"{self.stack.name}: still armed {timeout:g} s after LAND")
                if time.monotonic() - sent > 3.0:
                    sent = time.monotonic()
                    if px4:
                        self.conn.mav.command_long_send(self.sysid, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 6, 0, 0, 0, 0)
                    else:
                        self.conn.mav.command_long_send(self.sysid, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 9, 0, 0, 0, 0, 0)
        self.set_param_if("SIM_WIND_SPD", 0.0)
        self.set_param_if("SIM_WIND_T", 0.0)

    def set_param_if(self, name: str, value: float) -> None:
        """Set an ArduCopter SITL parameter (no-op for PX4)."""
        if self.stack.kind != "arducopter":
            return
        self.conn.mav.param_set_send(self.sysid, 1, name.encode(), float(value), M.MAV_PARAM_TYPE_REAL32)
        self.wait("PARAM_VALUE", lambda m: str(m.param_id).rstrip("\x00") == name, 5.0)
