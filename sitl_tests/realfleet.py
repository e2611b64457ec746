"""Real ArduCopter SITL / PX4 SIH fleets for the ``test_real_*`` tests (not a test module).

Every real vehicle stands on a ring of radius :data:`RING` m around :data:`CENTRE` (mission
ENU frame at :data:`ORIGIN`, ground 32.34 m AMSL, PX4 SIH's ground altitude, given to
ArduCopter as its home altitude too) at an angle of its own; a crossing mission sends each
vehicle to the antipode of where it stands, so every path crosses the centre, and lands it
there: the vehicles keep standing on the ring (at the other end) for the next test.

:class:`Probe` is a small pymavlink client of one vehicle, used between flights (never
during one: ArduCopter's MAVLink port takes one client at a time, PX4's offboard port is
bound by the ground station) to read where it is and land and disarm it when a test left
it in the air. :class:`RealFleet` builds missions from where its vehicles actually stand.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcs_tau.core import geo
from gcs_tau.flight.checks import in_termination
from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.mavlink.modes import autopilot_of
from gcs_tau.mavlink.state import VehicleState, unhealthy_sensors
from gcs_tau.sim.stacks import PX4_GROUND_ALT, RealStack, StackFleet, StackSpawn, missing_reason, sitl_dir

M = mavlink
STACKS_DIR = sitl_dir(Path(__file__).resolve().parent.parent)
STACKS_MISSING = missing_reason(STACKS_DIR)
"""Why the real stacks cannot be used (None when they can): every real-stack test skips with it."""
AC_TOLERANCE = 0.5
"""m: tracking tolerance of ArduCopter missions (it tracks within ~0.25 m)."""
PX4_TOLERANCE = 2.0
"""m: tracking tolerance of missions with PX4 SIH vehicles: with PX4's default EKF2 noise settings their
estimate wanders 0.3-0.5 m RMS even holding still, and 1.5 m was exceeded in 2 of ~90 flights (1.54 m and
1.69 m, at the start of the mission after a 0.7-0.9 m drift during the hold)."""
PX4_RMS = 0.8
"""m: what a nominal crossing of PX4 SIH with its defaults keeps (0.33-0.72 m per vehicle measured in four suite runs,
when the same vehicles held still at 0.08-0.65 m RMS; 0.52-0.74 m before the drag feed-forward)."""
APART = 1.0 + 2.0 * PX4_TOLERANCE + 0.5
"""m: how far apart vehicles must stand for a crossing of theirs with PX4 SIH to be planned: the PAZ radius
``safe_distance + 2 * tracking_tolerance`` of :func:`crossing_mission`, and 0.5 m more
(:meth:`RealFleet.spread_out`)."""
PX4_SIH_DRAG = 1.0
"""1/s: PX4 SIH's quadrotor airframe drag per unit mass (SIH_KDV 1 N/(m/s) on SIH_MASS 1 kg, PX4 1.15's
defaults, which airframe 10040_sihsim_quadx keeps), fed forward in its setpoints (docs/user-guide.md section 6)."""
AC_RMS = 0.2
"""m: what a nominal ArduCopter SITL crossing keeps (0.05-0.10 m for vehicles planned below 2 m/s,
0.14-0.15 m for one the planner sends at 3.8 m/s peak)."""
ORIGIN = (47.397742, 8.545594, PX4_GROUND_ALT)
CENTRE = np.array([15.0, 15.0])
RING = 8.0
"""m: radius of the ring the vehicles stand on (a crossing flies its diameter, 16 m)."""
START_ALT = 3.0
"""m above the ground: every start and goal."""
BOOTED = 150.0
"""s after its start from which a stack counts as booted (ArduCopter is ready ~42 s after its first
client, PX4 SIH ~25-40 s after start, both later on a busy machine)."""
FIX_WAIT = 30.0
"""s a booted stack gets for its 3D fix and pre-arm checks between flights: a PX4 SIH starved
during a flight once sent no fix for 90 s after, and was power-cycled (:meth:`RealFleet.settle`)."""
TERMINATION_WAIT = 20.0
"""s a vehicle in flight termination is given to leave it before it is power-cycled."""
STILL_WINDOW = 3.0
"""s: how long a PX4 SIH estimate must stand still before a mission is built from it."""
STILL_SPREAD = 0.5
"""m: the horizontal spread it stands still within (a mission start may be 2 m off; its hold wander is 0.1-0.5 m)."""


def ring_point(angle_deg: float) -> np.ndarray:
    """The ground point (3,) of the ring at ``angle_deg`` (from east, counter-clockwise), mission ENU."""
    a = math.radians(angle_deg)
    return np.array([CENTRE[0] + RING * math.cos(a), CENTRE[1] + RING * math.sin(a), 0.0])


def geodetic(p: np.ndarray) -> tuple[float, float]:
    lat, lon, _ = geo.local_to_geodetic(np.asarray(p, float)[None, :], ORIGIN, "enu")
    return float(lat[0]), float(lon[0])


def spawn(name: str, kind: str, angle_deg: float) -> StackSpawn:
    lat, lon = geodetic(ring_point(angle_deg))
    return StackSpawn(name, kind, lat, lon, PX4_GROUND_ALT)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- a pymavlink probe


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

    def __init__(self, stack: RealStack, timeout: float = 20.0, port: str = "mavlink") -> None:
        """``port``: ArduCopter's ``mavlink`` (SERIAL0, the ground station's) or ``serial1`` (a
        second MAVLink port, usable while gcs-tau flies on the first)."""
        self.stack = stack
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

    def mode(self) -> str:
        return str(mavutil.mode_string_v10(self.wait("HEARTBEAT")))

    def position(self, timeout: float = 90.0, *, settled: bool = True) -> np.ndarray:
        """Where the vehicle is (3,), mission ENU m, from GLOBAL_POSITION_INT, once it has one (a
        booting vehicle sends none, or lat = lon = 0, until its estimate uses GPS); ``settled``:
        also once its pre-arm checks pass (the estimate converged: PX4 SIH's first global
        positions jump by metres), and for PX4 its simulated sensors healthy (:data:`SIH_SENSORS`:
        AssertionError when they stay failing, so :meth:`RealFleet.settle` power-cycles the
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

    @staticmethod
    def _local(m: Any) -> np.ndarray:
        return np.asarray(geo.geodetic_to_local(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, ORIGIN, "enu"), float)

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


# --------------------------------------------------------------------------- fleets and missions


@dataclass
class RealVehicle:
    """One real vehicle of a fleet: its id in missions, its stack, where it stands and the ring
    point it was started on (ENU, m)."""

    id: str
    stack: RealStack
    ground: np.ndarray
    home: np.ndarray

    @property
    def connect_arg(self) -> str:
        return f"{self.id}={self.stack.connection}"


@dataclass
class RealFleet:
    """Real vehicles started by ``stacks``; missions are built from where they stand."""

    stacks: StackFleet
    vehicles: list[RealVehicle] = field(default_factory=list)
    restarted: list[str] = field(default_factory=list)
    """``"px2: why"`` for every vehicle :meth:`settle` power-cycled, in order."""

    @classmethod
    def start(cls, stacks: StackFleet, layout: Sequence[tuple[str, str, float]], *, hold: bool = True) -> RealFleet:
        """One stack per ``(id, kind, ring angle in degrees)``, started at once (not waited for);
        ``hold``: every ArduCopter held (:meth:`StackFleet.hold`), so that it boots now."""
        started = stacks.start([spawn(vid, kind, a) for vid, kind, a in layout], hold=hold)
        fleet = cls(stacks, [RealVehicle(vid, st, ring_point(a), ring_point(a))
                            for (vid, _, a), st in zip(layout, started, strict=True)])
        for st in started:
            if st.kind == "px4":
                stacks.quiet_px4_logger(st)
                stacks.raise_priority(st)
        return fleet

    def pick(self, *ids: str) -> list[RealVehicle]:
        by = {v.id: v for v in self.vehicles}
        return [by[i] for i in ids]

    def connect_args(self, vehicles: Sequence[RealVehicle] | None = None, *, drag: bool = True) -> list[str]:
        """``--connect ID=URL`` of each vehicle, and (``drag``: for ``fly``) the opt-in ``--drag-feed-forward
        ID=PER_S`` of each PX4 SIH (:data:`PX4_SIH_DRAG`, what ``gcs-tau tune --profile px4-sih`` prints for it)."""
        out: list[str] = []
        for v in vehicles if vehicles is not None else self.vehicles:
            out += ["--connect", v.connect_arg]
            if drag and v.stack.spawn.kind == "px4":
                out += ["--drag-feed-forward", f"{v.id}={PX4_SIH_DRAG:g}"]
        return out

    def settle(self, vehicles: Sequence[RealVehicle] | None = None, *, timeout: float = 30.0) -> None:
        """Every vehicle on the ground, disarmed, wind off, with a position estimate (a booting one
        is waited for); :attr:`RealVehicle.ground` is where it says it stands. The vehicles are
        landed and waited for all at once, one probe each.

        A vehicle that cannot fly the next test by itself is power-cycled
        (:meth:`StackFleet.restart`) and waited for as it boots: its process died (an earlier
        test killed it), it stays in flight termination (a PX4 SIH starved of CPU declares it; one that
        does not leave it needs a reboot), or landing it or reading its settled position failed. Each
        is restarted at most once per call; the restarts are listed in :attr:`restarted`."""
        errors: list[BaseException] = []

        def one(v: RealVehicle) -> None:
            try:
                dead = not v.stack.alive()
                if dead:
                    self.restart(v, "its process had exited")
                try:
                    pos = self._settle_one(v, timeout)
                except AssertionError as err:
                    if dead:
                        raise
                    self.restart(v, str(err))
                    pos = self._settle_one(v, timeout)
                v.ground = np.array([pos[0], pos[1], 0.0])
            except BaseException as err:  # raised in the caller's thread below
                errors.append(err)

        threads = [threading.Thread(target=one, args=(v,), daemon=True)
                   for v in (vehicles if vehicles is not None else self.vehicles)]
        for th in threads:
            th.start()
        for th in threads:
            th.join(2 * timeout + 400.0)  # bounded: a probe's own waits (land 90 s, position 90 s, twice) end first
        if errors:
            raise errors[0]
        if any(th.is_alive() for th in threads):
            raise AssertionError("settling the fleet did not finish")

    def _settle_one(self, v: RealVehicle, timeout: float) -> np.ndarray:
        """Land ``v``, then its settled position (3,); AssertionError when it stays in flight
        termination :data:`TERMINATION_WAIT` s (:attr:`RealVehicle.ground` is then where it lies,
        for its restart)."""
        with Probe(v.stack, timeout=timeout) as p:
            try:  # at once unless terminated; PX4 1.15 SIH leaves it by itself once it fell and disarmed (5 s after, measured)
                p.wait("HEARTBEAT", lambda m: not p.terminated(m), TERMINATION_WAIT)
            except AssertionError:
                with contextlib.suppress(AssertionError):
                    pos = p.position(10.0, settled=False)
                    v.ground = np.array([pos[0], pos[1], 0.0])
                raise AssertionError(f"{v.id}: in flight termination for {TERMINATION_WAIT:g} s") from None
            p.land()
            return p.position()

    def ready(self) -> list[str]:
        """:meth:`settle` then :meth:`spread_out`: every vehicle on the ground, disarmed, able to fly,
        where it says it stands, none inside another's PAZ. Returns the power-cycles this took
        (``"px2: why"``)."""
        before = len(self.restarted)
        self.settle()
        self.spread_out()
        return self.restarted[before:]

    def restart(self, v: RealVehicle, why: str) -> None:
        """Power-cycle ``v``'s stack (:meth:`StackFleet.restart`) standing where it was last known to
        stand (:attr:`RealVehicle.ground`: a vehicle booted at its first place could stand on
        another fleet's vehicle, which missions mixing both fleets cannot fly), noting why in
        :attr:`restarted`."""
        self.restarted.append(why if why.startswith(f"{v.id}:") else f"{v.id}: {why}")
        lat, lon = geodetic(v.ground)
        self.stacks.restart(v.stack, dataclasses.replace(v.stack.spawn, lat=lat, lon=lon))

    def spread_out(self, apart: float = APART) -> None:
        """Power-cycle on its :attr:`RealVehicle.home` every vehicle standing less than ``apart`` m
        (horizontally) from another, and wait for it (:meth:`settle`); if that still leaves two too
        close, the whole fleet. Flights aborted mid-way leave their vehicles nearer the centre
        each time (ArduCopter flies on for GUID_TIMEOUT after ``fly`` is killed), until a crossing
        from where they stand cannot be planned: starts inside each other's PAZ."""
        for everyone in (False, True):
            close = [(a, b, d) for k, a in enumerate(self.vehicles) for b in self.vehicles[k + 1:]
                     if (d := float(np.hypot(*(a.ground - b.ground)[:2]))) < apart]
            if not close:
                return
            moved = list(self.vehicles) if everyone else [v for v in self.vehicles if any(v.id in (a.id, b.id) for a, b, _ in close)]
            for v in moved:
                a, b, d = next((c for c in close if v.id in (c[0].id, c[1].id)), close[0])
                v.ground = v.home.copy()
                self.restart(v, f"{a.id} and {b.id} stood {d:.2f} m apart (less than {apart:g} m): restarted at its home point")
            self.settle(moved)
        raise AssertionError(f"vehicles still closer than {apart:g} m after restarting the fleet at its home points")

    def mission(self, path: Path, name: str, vehicles: Sequence[RealVehicle], *, tolerance: float, **kw: Any) -> Path:
        """:func:`crossing_mission` of ``vehicles`` from where they stand."""
        return crossing_mission(path, name, [(v.id, v.ground) for v in vehicles], tolerance=tolerance, **kw)


def crossing_mission(path: Path, name: str, grounds: Sequence[tuple[str, np.ndarray]], *, tolerance: float,
                     arrival_time: float | str = 20.0, safe_distance: float = 1.0, seed: int = 1,
                     via_offset: float | None = None, via_tolerance: float = 1.0) -> Path:
    """Write a crossing mission: each vehicle ``(id, ground point)`` from :data:`START_ALT` m above its
    ground point to the antipode of it on the ring, as high; the PAZ sized for ``tolerance`` (m).
    ``via_offset``: each vehicle also flies through (``via_mode: pass``, within ``via_tolerance`` m)
    the point that far (m) to the left of the centre as seen from its start, as high: two legs
    instead of one diameter."""
    paz = 2.0 * (safe_distance + 2.0 * tolerance)
    lines = [f"name: {name}", "frame: enu", f"origin: {{lat: {ORIGIN[0]}, lon: {ORIGIN[1]}, alt: {ORIGIN[2]}}}",
             f"arrival_time: {arrival_time}", "limits: {vmax: 4.0, amax: 2.0}", f"paz: {{diameter: {paz:g}, height: {paz:g}}}",
             f"safe_distance: {safe_distance}", f"tracking_tolerance: {tolerance}",
             "geofence: {min: [0.0, 0.0, 0.0], max: [30.0, 30.0, 12.0]}",
             f"planner: {{strategy: tau-h, particles: 40, iterations: 150, seed: {seed}}}"]
    if via_offset is not None:
        lines += ["via_mode: pass", f"via_tolerance: {via_tolerance}"]
    lines.append("vehicles:")
    for vid, g in grounds:
        goal = np.array([2 * CENTRE[0] - g[0], 2 * CENTRE[1] - g[1]])
        via = ""
        if via_offset is not None:
            u = (CENTRE - np.asarray(g[:2], float)) / np.linalg.norm(CENTRE - np.asarray(g[:2], float))
            q = CENTRE + via_offset * np.array([-u[1], u[0]])
            via = f", via: [[{q[0]:.3f}, {q[1]:.3f}, {START_ALT}]]"
        lines.append(f"  - {{id: {vid}, start: [{g[0]:.3f}, {g[1]:.3f}, {START_ALT}]{via}, goal: [{goal[0]:.3f}, {goal[1]:.3f}, {START_ALT}]}}")
    path.write_text("\n".join(lines) + "\n")
    return path
