"""What the phases of one flight share: options, clocks, links, log, console, and the rows waiting for the log."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from gcs_tau.core.mission import Mission
from gcs_tau.flight.budget import LinkNeed
from gcs_tau.flight.checks import CheckResult
from gcs_tau.flight.clock import MissionClock
from gcs_tau.flight.console import Console
from gcs_tau.flight.delivery import PlanDelivery
from gcs_tau.flight.lockstep import FleetLockstep
from gcs_tau.flight.log import FlightLog
from gcs_tau.flight.observer import FlightObserver  # live-view hook (issue 28)
from gcs_tau.flight.options import ACK_TIMEOUT, COMMAND_ATTEMPTS, MIN_WALL_TIMEOUT, FlightLimits, FlyOptions
from gcs_tau.flight.rate import LADDER_HZ
from gcs_tau.flight.streaming import SetpointStreamer
from gcs_tau.flight.streamrates import POSITION_LADDER_HZ, TelemetryPlan
from gcs_tau.flight.telemetry import LiveTelemetry
from gcs_tau.flight.vehicle import PlannedVehicle
from gcs_tau.mavlink.command import PendingCommand
from gcs_tau.mavlink.forward import ForwardRelay
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import LinkError, VehicleLink
from gcs_tau.mavlink.port import LinkPort, PortError, port_for
from gcs_tau.mavlink.traffic import span_rates

MIN_ACK_WAIT = 0.05
"""Wall s added to the round trip before a command is retried (the vehicle's own handling)."""


class Session:
    """The shared state of one flight's phases.

    ``delivery`` how the plan reaches the vehicles (:class:`gcs_tau.flight.delivery.PlanDelivery`;
    ``streamer``, the setpoint streams, is it today) and its mission ``clock``; ``hub`` drives every
    link opened (``links``), ``telemetry`` what each vehicle reported. ``phase`` names the current phase (for the
    status line). Track and setpoint rows reach the log through :meth:`flush_rows` once
    their mission times are final.
    """

    def __init__(self, mission: Mission, vehicle_ids: list[str], opts: FlyOptions, log: FlightLog, console: Console,
                 signing_key: bytes | None, *, limits: FlightLimits | None = None, follow_vehicle_clock: bool = False,
                 streams: TelemetryPlan | None = None, lockstep: bool = False) -> None:
        self.mission = mission
        self.opts = opts
        self.limits = limits if limits is not None else FlightLimits.of(opts, float(mission.tracking_tolerance))
        self.follow_vehicle_clock = follow_vehicle_clock
        """The fleet runs on one clock (the simulated fleet): timeouts, silences and the mission clock follow it."""
        self.log = log
        self.console = console
        self.signing_key = signing_key
        self.streams = streams if streams is not None else TelemetryPlan(POSITION_LADDER_HZ[-1])
        """the telemetry the flight asks for (:mod:`gcs_tau.flight.streamrates`; without one, the fastest)"""
        # the rate the flight chose (:class:`gcs_tau.flight.flight.Flight`), else the top of the ladder
        self.streamer = SetpointStreamer(MissionClock(opts.speedup), opts.rate if opts.rate is not None else LADDER_HZ[-1])
        self.delivery: PlanDelivery = self.streamer
        self.clock = self.delivery.clock
        self.hub = LinkHub([])
        self.links: dict[str, VehicleLink] = {}
        self.ports: dict[str, LinkPort] = {}
        """the physical links by connection string (vehicles with equal strings share one)"""
        self.budget: list[LinkNeed] = []
        """what the flight was predicted to need of each link (:mod:`gcs_tau.flight.budget`)"""
        self.streams_set: dict[str, list[str]] = {}
        """vehicle id -> the messages whose rate the flight set and puts back at the end (:mod:`.phases.streams`)"""
        self.timeouts_set: dict[str, tuple[str, float, int]] = {}
        """vehicle id -> (parameter, its own value, its MAV_PARAM_TYPE): the setpoint timeout the flight
        changed and puts back at the end (:mod:`.phases.timeout`)"""
        self.stream_commands: dict[str, tuple[list[PendingCommand], dict[str, PendingCommand]]] = {}
        """vehicle id -> its stream requests sent as soon as it was heard (a scaled flight, :mod:`.phases.connect`)"""
        self.traffic_marks: dict[str, dict[str, tuple[float, int, int]]] = {}
        """mark name -> {vehicle id or connection string: (monotonic s, up bytes, down bytes)}"""
        self.telemetry = {v: LiveTelemetry(mission, self.clock) for v in vehicle_ids}
        self.lockstep = FleetLockstep(lambda vid: self.telemetry[vid].clockmap if vid in self.telemetry else None,
                                      lambda: list(self.telemetry), opts.speedup, before_wait=self.flush_rows) if lockstep else None
        """The fleet is lock-stepped to the stream (``fly --sim``, :mod:`gcs_tau.flight.lockstep`; with ``follow_vehicle_clock``)."""
        self.streamer.lockstep = self.lockstep
        self.forward: ForwardRelay | None = None
        """``--forward``: the relay of every link's traffic to other tools (opened by the connect phase)."""
        self.phase = "init"
        self.observer: FlightObserver | None = None  # live-view hook (issue 28): told the status and events

    # ------------------------------------------------------------------ helpers

    def wall(self, vehicle_seconds: float) -> float:
        """Wall seconds of a vehicle-time duration, with the :data:`gcs_tau.flight.options.MIN_WALL_TIMEOUT` floor."""
        return max(self.clock.wall_span(vehicle_seconds), MIN_WALL_TIMEOUT)

    def ack_timeout(self) -> float:
        """Wall s to wait for a COMMAND_ACK before a retry: ``ACK_TIMEOUT`` vehicle s (how long the
        vehicle may take to answer), but at least twice the slowest link's round trip (TIMESYNC),
        so that a slow radio is not retried before its answer could be back, nor a simulated
        vehicle at a speedup retried only when it has long given up (ArduPilot disarms an armed
        vehicle that does not take off within 10 s)."""
        rtt = max((2.0 * link.latency for link in self.links.values()), default=0.0)
        return max(ACK_TIMEOUT / self.opts.speedup, 2.0 * rtt + MIN_ACK_WAIT)

    def command_options(self, attempts: int | None = None) -> dict[str, Any]:
        """Keyword arguments of a link command: the ack timeout and ``attempts`` (default :data:`gcs_tau.flight.options.COMMAND_ATTEMPTS`)."""
        return {"timeout": self.ack_timeout(), "attempts": COMMAND_ATTEMPTS if attempts is None else attempts}

    def ack_wait(self, attempts: int | None = None) -> float:
        """Wall seconds to wait for the acknowledgement of a batch of commands (every retry and one more)."""
        return self.ack_timeout() * ((COMMAND_ATTEMPTS if attempts is None else attempts) + 1)

    def event(self, name: str, vehicle: str | None = None, say: str | None = None, **detail: Any) -> None:
        """Log an event (with the mission time once the epoch is fixed); ``say`` it on the console."""
        self.log.mission_time = self.clock.mission_time() if self.clock.fixed else None
        self.log.event(name, vehicle, **detail)
        if self.observer is not None:  # live-view hook (issue 28)
            self.observer.event(name, vehicle, self.log.mission_time, detail)
        if say:
            self.console.line(say)

    # ------------------------------------------------------------------ links and setpoints

    def open_link(self, v: PlannedVehicle) -> VehicleLink:
        """Open the link of ``v`` (``LinkError`` if it cannot be), its telemetry recorded and its tlog
        written; a vehicle whose connection string another vehicle already opened joins that link."""
        url = v.entry.connect
        try:
            port = port_for(self.ports, url, baud=v.entry.baud, signing_key=self.signing_key,
                            heartbeat_period=max(0.05, 1.0 / self.opts.speedup))
        except PortError as err:
            raise LinkError(f"vehicle {v.id}: {err}") from None
        link = VehicleLink(v.id, url, sysid=v.entry.sysid, autopilot=v.entry.autopilot, tlog=self.log.tlog_path(v.id), port=port)
        link.handlers.append(self.telemetry[v.id].on_message)
        self.links[v.id] = link
        self.hub.links.append(link)
        return link

    def mark_traffic(self, name: str) -> None:
        """Remember every vehicle's and link's byte counts now (``mission start``, ``mission complete``)."""
        now = time.monotonic()
        marks = {vid: (now, *link.traffic.snapshot()) for vid, link in self.links.items()}
        marks.update({url: (now, *port.traffic.snapshot()) for url, port in self.ports.items()})
        self.traffic_marks[name] = marks

    def traffic_figures(self) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
        """(per vehicle, per link) byte figures for the summary: totals, mean and peak B/s over the
        flight (``up``/``down``), and the mean B/s of the mission (``mission``, from its start to its end)."""
        start, end = self.traffic_marks.get("mission start", {}), self.traffic_marks.get("mission complete", {})
        vehicles = {vid: {**link.traffic.figures(), "mission": span_rates(start.get(vid), end.get(vid))}
                    for vid, link in self.links.items()}
        needs = {n.link: n.record() for n in self.budget}
        links = {url: {"vehicles": [x.name for x in port.links], **port.traffic.figures(),
                       "mission": span_rates(start.get(url), end.get(url)), "predicted": needs.get(url)}
                 for url, port in self.ports.items()}
        return vehicles, links

    def traffic_status(self) -> str | None:
        """The live status line's part: B/s up and down over the last second, every link together,
        and the busiest link's share of its capacity when one is known."""
        if not self.ports:
            return None
        now = time.monotonic()
        up = sum(p.traffic.up.recent(now) for p in self.ports.values())
        down = sum(p.traffic.down.recent(now) for p in self.ports.values())
        text = f"link {up / 1e3:.1f}/{down / 1e3:.1f} kB/s up/down"
        caps = {n.link: n.capacity for n in self.budget if n.capacity}
        shares = [(p.traffic.up.recent(now) + p.traffic.down.recent(now)) / caps[url] for url, p in self.ports.items() if url in caps]
        if shares:
            text += f" ({max(shares):.0%} of capacity)"
        return text

    def stamp_rows(self) -> None:
        """Give every new track row its mission time, once (the epoch may move later), and
        hand it to the log (buffered); only once the epoch is fixed. A vehicle flying its plan on its
        own clock (on board) has it from its own stamp (:meth:`PlanDelivery.vehicle_time`): a GCS or
        simulator that stalled does not shift it."""
        if not self.clock.fixed:
            return
        for vid, tel in self.telemetry.items():
            for row in tel.unwritten():
                own = None if row.boot is None else self.delivery.vehicle_time(vid, row.boot)
                t = self.clock.mission_time(row.wall) if own is None else own
                tel.times.append(t)
                self.log.track(vid, (t, *row.pos, *row.vel, row.mode, row.armed))

    def flush_rows(self, final: bool = False, until: float | None = None) -> bool:
        """Write buffered track/setpoint rows once their mission times are final (``final``:
        the flight is over; without a synchronised start mission time 0 is now). With ``until`` (monotonic s) the
        setpoint rows stop there and the rest waits for the next call (the flight loop's, before a tick: 200 vehicles'
        rows, ten a second each, about 10 us a row); a move of the epoch flushes everything first (the loop's follow,
        a lock-stepped fleet's wait), so every row keeps the times it had. Whether every row is written (False: some
        wait for the next call)."""
        if final and not self.clock.fixed:
            self.clock.fix(time.monotonic())
        if not self.clock.fixed:
            return True
        self.stamp_rows()
        done = True
        for vid, row in self.delivery.setpoint_rows():
            self.log.setpoint(vid, row)
            if until is not None and time.monotonic() >= until:
                done = False
                break
        self.log.flush()
        return done

    # ------------------------------------------------------------------ vehicle time

    def _fleet_clock(self) -> float | None:
        """Vehicle s: the newest ``time_boot_ms`` any vehicle reported, when the fleet runs on
        one clock (:attr:`follow_vehicle_clock`: the simulated fleet); else None."""
        if not self.follow_vehicle_clock:
            return None
        boots = [b for b in (tel.clockmap.last_boot for tel in self.telemetry.values()) if b is not None]
        return max(boots) if boots else None

    def vehicle_clock(self) -> Callable[[], float]:
        """A clock of vehicle seconds for a timeout starting now: the fleet's clock when it has
        one (it stops while a starved simulator does), else the monotonic clock at the speedup
        (real vehicles: wall time)."""
        if self._fleet_clock() is not None:
            return lambda: self._fleet_clock() or 0.0
        return lambda: time.monotonic() * self.opts.speedup

    def wait(self, condition: Callable[[], bool], vehicle_seconds: float,
             on_step: Callable[[float], None] | None = None) -> bool:
        """Pump the links until ``condition()`` (True) or ``vehicle_seconds`` passed on the
        vehicles' clock (:meth:`vehicle_clock`; False), calling ``on_step(elapsed vehicle s)``
        after each pump. A fleet clock that stops (the simulator gone) ends the wait
        ``link_timeout`` wall s after it was due."""
        clock = self.vehicle_clock()
        start = clock()
        step = None if on_step is None else lambda: on_step(clock() - start)
        self.hub.wait_until(lambda: condition() or clock() - start >= vehicle_seconds,
                            self.wall(vehicle_seconds) + self.opts.link_timeout, on_step=step)
        return condition()

    def silences(self, ids: list[str], now: float) -> dict[str, float]:
        """Seconds each vehicle of ``ids`` has been silent.

        Each vehicle on its own clock (real vehicles): the time since its last message, in
        vehicle time (wall time at speedup 1). A fleet on one clock: how far its last report
        trails the newest report of the fleet, in vehicle time, and at least the wall time
        since the fleet as a whole last spoke (the fleet silent together is a lost link as on
        a real radio, not a stopped clock to be waited for); one that spoke after its last report
        carrying its clock (HEARTBEATs only, say) is as silent as that on the wall clock, as a
        real vehicle: whether its position is reported is :meth:`unreported`'s."""
        fleet = self._fleet_clock()
        if fleet is None:
            return {v: self.links[v].rx_age(now) * self.opts.speedup for v in ids}
        fleet_age = self._fleet_age(now)
        out = {}
        for v in ids:
            cm, spoke = self.telemetry[v].clockmap, self.links[v].state.last_rx
            wall_age = min(self.links[v].rx_age(now), self._since_wait(now)) * self.opts.speedup
            behind = fleet - cm.last_boot if cm.last_boot is not None else wall_age
            if spoke is not None and cm.last_rx is not None and spoke > cm.last_rx:
                behind = min(behind, wall_age)
            out[v] = max(behind, fleet_age)
        return out

    def _since_wait(self, now: float) -> float:
        """Wall s since a lock-stepped fleet last waited for the GCS (its silence then was the GCS's; inf without lock-step)."""
        return now - self.lockstep.released if self.lockstep is not None else float("inf")

    def _fleet_age(self, now: float) -> float:
        """Wall s since the fleet as a whole last spoke, not counting a wait of a lock-stepped fleet for the GCS."""
        return min(min(link.rx_age(now) for link in self.links.values()), self._since_wait(now))

    def unreported(self, ids: list[str], now: float) -> dict[str, float]:
        """Seconds since each vehicle of ``ids`` last reported its position (GLOBAL_POSITION_INT), in
        vehicle time as :meth:`silences` (a fleet on one clock: how far its last position trails the
        fleet's newest report, at least the wall time the whole fleet has been silent). A vehicle
        still speaking (HEARTBEATs, acknowledgements) but reporting no position cannot be monitored:
        the monitor judges it as lost. Vehicles without a position yet are left out."""
        fleet = self._fleet_clock()
        fleet_age = self._fleet_age(now) if fleet is not None else 0.0
        out = {}
        for v in ids:
            p = self.links[v].state.position
            if p is None:
                continue
            out[v] = (now - p.rx) * self.opts.speedup if fleet is None else max(fleet - p.time_boot_s, fleet_age)
        return out


class Refused(Exception):
    """The flight did not start (bad link, failed checks, arming refused): nothing flew.

    ``failed_checks`` are the pre-flight checks that failed when that was the reason."""

    def __init__(self, reason: str, failed_checks: list[CheckResult] | None = None) -> None:
        super().__init__(reason)
        self.failed_checks = list(failed_checks or [])
