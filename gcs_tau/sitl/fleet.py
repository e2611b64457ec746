"""A real fleet kept flyable: real SITL vehicles (:mod:`gcs_tau.sitl.stacks`) waited for until each
is on the ground, disarmed, able to arm and where it says it stands (:meth:`RealFleet.settle`); one
that cannot fly by itself (its process exited, it stays in flight termination, its checks or PX4
SIH's simulated sensors keep failing) is power-cycled where it stands; vehicles too close to fly a
plan are restarted at their homes (:meth:`RealFleet.spread_out`). :func:`stack_starved` reads a
flight log for a stack that failed by itself (a machine too busy for PX4 SIH, not the ground
station) and :func:`recover` power-cycles it. Positions are ENU m at the fleet's origin.
"""

from __future__ import annotations

import contextlib
import dataclasses
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs_tau.core import geo
from gcs_tau.flight.log import read_summary, read_track
from gcs_tau.mavlink.dialect import mavutil
from gcs_tau.sitl.probe import SIH_SENSORS, TERMINATION_WAIT, Probe
from gcs_tau.sitl.stacks import RealStack, StackFleet, StackSpawn

RECHARGE_BELOW = 50
"""%: a vehicle whose battery reports less when it is settled is power-cycled, a fresh battery (``fly``
refuses below 30 %; a simulated battery drains a few % each flight)."""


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
    origin: tuple[float, float, float]
    """lat, lon (deg), alt (m AMSL) of the ENU frame of :attr:`RealVehicle.ground` and ``home``."""
    vehicles: list[RealVehicle] = field(default_factory=list)
    restarted: list[str] = field(default_factory=list)
    """``"px2: why"`` for every vehicle :meth:`settle` power-cycled, in order."""
    apart: float = 0.0
    """m: :meth:`spread_out`'s default distance (0: vehicles may stand anywhere)."""
    drag: float = 0.0
    """1/s: the PX4 SIH airframe drag :meth:`connect_args` feeds forward (0: none)."""

    @classmethod
    def start(cls, stacks: StackFleet, spawns: Sequence[StackSpawn], origin: tuple[float, float, float], *,
              hold: bool = True, apart: float = 0.0, drag: float = 0.0) -> RealFleet:
        """One stack per spawn (its name the vehicle's id), started at once (not waited for), each
        vehicle's home where it is spawned (ENU at ``origin``, on the ground); ``hold``: every
        ArduCopter held (:meth:`StackFleet.hold`), so that it boots now; ``apart``, ``drag``: see
        :attr:`apart`, :attr:`drag`."""
        started = stacks.start(spawns, hold=hold)
        fleet = cls(stacks, origin, apart=apart, drag=drag)
        for sp, st in zip(spawns, started, strict=True):
            home = np.asarray(geo.geodetic_to_local(sp.lat, sp.lon, origin[2], origin, "enu"), float)
            home[2] = 0.0
            fleet.vehicles.append(RealVehicle(sp.name, st, home.copy(), home))
        for st in started:
            if st.kind == "px4":
                stacks.quiet_px4_logger(st)
                stacks.raise_priority(st)
        return fleet

    def pick(self, *ids: str) -> list[RealVehicle]:
        by = {v.id: v for v in self.vehicles}
        return [by[i] for i in ids]

    def connect_args(self, vehicles: Sequence[RealVehicle] | None = None, *, drag: bool = True) -> list[str]:
        """``--connect ID=URL`` of each vehicle, and (``drag``, when :attr:`drag` > 0) the opt-in
        ``--drag-feed-forward ID=PER_S`` of each PX4 SIH."""
        out: list[str] = []
        for v in vehicles if vehicles is not None else self.vehicles:
            out += ["--connect", v.connect_arg]
            if drag and self.drag > 0 and v.stack.spawn.kind == "px4":
                out += ["--drag-feed-forward", f"{v.id}={self.drag:g}"]
        return out

    def settle(self, vehicles: Sequence[RealVehicle] | None = None, *, timeout: float = 30.0) -> None:
        """Every vehicle on the ground, disarmed, wind off, with a position estimate (a booting one
        is waited for); :attr:`RealVehicle.ground` is where it says it stands. The vehicles are
        landed and waited for all at once, one probe each.

        A vehicle that cannot fly the next test by itself is power-cycled
        (:meth:`StackFleet.restart`) and waited for as it boots: its process died (an earlier
        test killed it), it stays in flight termination (a PX4 SIH starved of CPU declares it; one that
        does not leave it needs a reboot), its battery is below :data:`RECHARGE_BELOW` (a fresh one),
        or landing it or reading its settled position failed. Each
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
        with Probe(v.stack, self.origin, timeout=timeout) as p:
            try:  # at once unless terminated; PX4 1.15 SIH leaves it by itself once it fell and disarmed (5 s after, measured)
                p.wait("HEARTBEAT", lambda m: not p.terminated(m), TERMINATION_WAIT)
            except AssertionError:
                with contextlib.suppress(AssertionError):
                    pos = p.position(10.0, settled=False)
                    v.ground = np.array([pos[0], pos[1], 0.0])
                raise AssertionError(f"{v.id}: in flight termination for {TERMINATION_WAIT:g} s") from None
            p.land()
            pos = p.position()
            left = p.battery()
            if left is not None and left < RECHARGE_BELOW:  # a simulated battery drains flight after flight
                raise AssertionError(f"{v.id}: battery {left} % (below {RECHARGE_BELOW} %): a fresh one")
            return pos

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
        lat, lon, _ = geo.local_to_geodetic(np.asarray(v.ground, float)[None, :], self.origin, "enu")
        self.stacks.restart(v.stack, dataclasses.replace(v.stack.spawn, lat=float(lat[0]), lon=float(lon[0])))

    def spread_out(self, apart: float | None = None) -> None:
        """Power-cycle on its :attr:`RealVehicle.home` every vehicle standing less than ``apart`` m
        (horizontally) from another, and wait for it (:meth:`settle`); if that still leaves two too
        close, the whole fleet. Flights aborted mid-way leave their vehicles nearer the centre
        each time (ArduCopter flies on for GUID_TIMEOUT after ``fly`` is killed), until a crossing
        from where they stand cannot be planned: starts inside each other's PAZ. ``apart``: default
        :attr:`apart`."""
        apart = self.apart if apart is None else apart
        for everyone in (False, True):
            close = self._closer_than(apart)
            if not close:
                return
            moved = list(self.vehicles) if everyone else [v for v in self.vehicles if any(v.id in (a.id, b.id) for a, b, _ in close)]
            for v in moved:
                a, b, d = next((c for c in close if v.id in (c[0].id, c[1].id)), close[0])
                v.ground = v.home.copy()
                self.restart(v, f"{a.id} and {b.id} stood {d:.2f} m apart (less than {apart:g} m): restarted at its home point")
            self.settle(moved)
        if close := self._closer_than(apart):
            pairs = ", ".join(f"{a.id}-{b.id} {d:.2f} m" for a, b, d in close)
            raise AssertionError(f"vehicles still closer than {apart:g} m after restarting the fleet at its home points: {pairs}")

    def _closer_than(self, apart: float) -> list[tuple[RealVehicle, RealVehicle, float]]:
        """Every pair of vehicles standing less than ``apart`` m apart horizontally, with that distance (m)."""
        return [(a, b, d) for k, a in enumerate(self.vehicles) for b in self.vehicles[k + 1:]
                if (d := float(np.hypot(*(a.ground - b.ground)[:2]))) < apart]


# --------------------------------------------------------------------------- a stack that failed by itself

STARVED_SIGNS = ("No valid data from", "failed: TIMEOUT")
"""What PX4 SIH says when its own simulated sensors time out ("Preflight Fail: No valid data from
Baro 0", "BARO #0 failed: TIMEOUT!"): the SIH module, which simulates them inside the autopilot's
process, was not scheduled in time. It then declares a failsafe and lands or terminates."""


ESTIMATE_JUMP = 10.0
"""m/s^2: a PX4 SIH velocity estimate changing faster than this between two samples (and by 0.8 m/s
or more) was reset, not flown: the quadrotor tilts at most 35 deg (< 7 m/s^2) and the plans ask
2 m/s^2. Seen beside two CPU hogs: 1.73 -> 0.42 m/s in 0.09 s, then a 2.2 m "tracking error"
against an estimate the vehicle no longer flew by, and no STATUSTEXT."""


def _sends(tlog: Path, mtype: str) -> bool:
    """Whether the vehicle of ``tlog`` sent any ``mtype`` message."""
    conn = mavutil.mavlink_connection(str(tlog))
    try:
        return conn.recv_match(type=mtype, blocking=False) is not None
    finally:
        conn.close()


def stack_starved(log: Path) -> str | None:
    """Why a stack of the flight in ``log`` failed by itself, or None: the first of
    :data:`STARVED_SIGNS` a vehicle said (``"px1: ..."``, from its tlog: only the stack's own words
    count), a PX4 refused for pre-arm checks failing with no reason but the simulated sensors
    (:data:`SIH_SENSORS`) its SYS_STATUS reports unhealthy, or with no reason at all while it sent
    no BATTERY_STATUS (SIH's battery simulation stopped: seen beside two CPU hogs, its pre-arm
    checks had passed a minute before), or a PX4 velocity estimate that jumped
    (:data:`ESTIMATE_JUMP`, from its track)."""
    for tlog in sorted(log.glob("*.tlog")):
        conn = mavutil.mavlink_connection(str(tlog))
        try:
            while (m := conn.recv_match(type="STATUSTEXT", blocking=False)) is not None:
                text = str(m.text).strip()
                if any(sign in text for sign in STARVED_SIGNS):
                    return f"{tlog.stem}: {text}"
        finally:
            conn.close()
    summary = read_summary(log)
    for check in summary.get("failed_checks") or []:
        tlog = log / f"{check['vehicle']}.tlog"
        detail = str(check["detail"])
        if check["check"] != "armable" or summary["vehicles"].get(check["vehicle"], {}).get("autopilot") != "px4":
            continue
        head = "pre-arm checks fail: SYS_STATUS reports "
        said = detail.removeprefix(head).removesuffix(" unhealthy")
        if detail.startswith(head) and set(said.split(", ")) <= set(SIH_SENSORS):  # no refusal text, only simulated sensors
            return f"{check['vehicle']}: pre-arm checks failing, SYS_STATUS reports {said} unhealthy (PX4 SIH's simulated sensors stopped)"
        if "no reason sent" in detail and tlog.exists() and not _sends(tlog, "BATTERY_STATUS"):
            return (f"{check['vehicle']}: pre-arm checks failing with no reason and no BATTERY_STATUS sent "
                    "(PX4 SIH's simulated battery stopped publishing)")
    for vid, v in summary["vehicles"].items():
        path = log / "track" / f"{vid}.csv"
        if v.get("autopilot") != "px4" or not path.exists():
            continue
        tr = read_track(path)
        dt, dv = np.diff(tr.t), np.linalg.norm(np.diff(tr.vel, axis=0), axis=1)
        jump = (dt > 0) & (dv >= 0.8) & (dv > ESTIMATE_JUMP * np.where(dt > 0, dt, 1.0))
        if jump.any():
            k = int(np.argmax(jump))
            return f"{vid}: velocity estimate jumped by {dv[k]:.2f} m/s in {dt[k]:.2f} s at t = {tr.t[k]:.1f} s (PX4 SIH's simulated vehicle or its estimate)"
    return None


def recover(fleet: RealFleet, vehicles: Sequence[RealVehicle], starved: str) -> list[str]:
    """After a flight in which a stack failed by itself (``starved``, ``"px3: why"`` from
    :func:`stack_starved`): ``vehicles`` landed and settled (:meth:`RealFleet.settle`), and the
    vehicle that failed power-cycled where it lies unless settling did. Why (seen in a quiet benchmark
    run): a PX4 SIH whose simulated vehicle stopped dead at 2.3 m/s mid-flight (its velocity
    estimate jumped, its attitude froze) landed, reported healthy sensors and passing pre-arm
    checks, and then never climbed above 1.3 m again. The fleet is then spread out
    (:meth:`RealFleet.spread_out`): a flight that failed mid-way can leave two vehicles inside each
    other's PAZ, from where the flight again cannot be planned. Returns the power-cycles done
    (``"px3: why"``)."""
    before = len(fleet.restarted)
    fleet.settle(vehicles)
    vid, _, why = starved.partition(": ")
    failed = [v for v in vehicles if v.id == vid and not any(r.startswith(f"{vid}:") for r in fleet.restarted[before:])]
    for v in failed:
        fleet.restart(v, f"its stack failed by itself in the flight before ({why})")
    if failed:
        fleet.settle(failed)
    fleet.spread_out()
    return fleet.restarted[before:]
