"""What the phases of one flight share: options, clocks, links, log, console, and the rows waiting for the log."""

from __future__ import annotations

import time
from typing import Any

from gcs_tau.core.mission import Mission
from gcs_tau.flight.checks import CheckResult
from gcs_tau.flight.clock import MissionClock, TickGrid
from gcs_tau.flight.console import Console
from gcs_tau.flight.log import FlightLog
from gcs_tau.flight.options import FlyOptions
from gcs_tau.flight.stream import StreamTarget, send_setpoints
from gcs_tau.flight.telemetry import LiveTelemetry
from gcs_tau.flight.vehicle import PlannedVehicle
from gcs_tau.mavlink.forward import ForwardRelay
from gcs_tau.mavlink.hub import LinkHub
from gcs_tau.mavlink.link import VehicleLink


class Session:
    """The shared state of one flight's phases.

    ``clock`` the mission clock, ``grid`` the setpoint ticks, ``hub`` drives every link
    opened (``links``), ``telemetry`` what each vehicle reported, ``streams`` the setpoint
    streams of the vehicles past the checks. ``phase`` names the current phase (for the
    status line). Track and setpoint rows reach the log through :meth:`flush_rows` once
    their mission times are final.
    """

    def __init__(self, mission: Mission, vehicle_ids: list[str], opts: FlyOptions, log: FlightLog, console: Console,
                 signing_key: bytes | None) -> None:
        self.mission = mission
        self.opts = opts
        self.log = log
        self.console = console
        self.signing_key = signing_key
        self.clock = MissionClock(opts.speedup)
        self.grid = TickGrid(opts.rate)
        self.hub = LinkHub([])
        self.links: dict[str, VehicleLink] = {}
        self.telemetry = {v: LiveTelemetry(mission, self.clock) for v in vehicle_ids}
        self.streams: dict[str, StreamTarget] = {}
        self.forward: ForwardRelay | None = None
        """``--forward``: the relay of every link's traffic to other tools (opened by the connect phase)."""
        self.phase = "init"
        self._boot = time.monotonic()

    # ------------------------------------------------------------------ helpers

    def wall(self, vehicle_seconds: float) -> float:
        """Wall seconds of a vehicle-time duration, with the :attr:`FlyOptions.min_wall_timeout` floor."""
        return max(self.clock.wall_span(vehicle_seconds), self.opts.min_wall_timeout)

    def command_options(self, attempts: int | None = None) -> dict[str, Any]:
        """Keyword arguments of a link command: the ack timeout and ``attempts`` (default ``command_attempts``)."""
        return {"timeout": self.opts.ack_timeout, "attempts": self.opts.command_attempts if attempts is None else attempts}

    def ack_wait(self) -> float:
        """Wall seconds to wait for the acknowledgement of a batch of commands (every retry and one more)."""
        return self.opts.ack_timeout * (self.opts.command_attempts + 1)

    def event(self, name: str, vehicle: str | None = None, say: str | None = None, **detail: Any) -> None:
        """Log an event (with the mission time once the epoch is fixed); ``say`` it on the console."""
        self.log.mission_time = self.clock.mission_time() if self.clock.fixed else None
        self.log.event(name, vehicle, **detail)
        if say:
            self.console.line(say)

    # ------------------------------------------------------------------ links and setpoints

    def open_link(self, v: PlannedVehicle) -> VehicleLink:
        """Open the link of ``v`` (``LinkError`` if it cannot be), its telemetry recorded and its tlog written."""
        link = VehicleLink(v.id, v.entry.connect, sysid=v.entry.sysid, autopilot=v.entry.autopilot, signing_key=self.signing_key,
                           tlog=self.log.tlog_path(v.id), heartbeat_period=max(0.05, 1.0 / self.opts.speedup), baud=v.entry.baud)
        link.handlers.append(self.telemetry[v.id].on_message)
        self.links[v.id] = link
        self.hub.links.append(link)
        return link

    def send_tick(self, k: int, deadline: float) -> None:
        """Send tick ``k`` to every streaming vehicle (the plan from t = 0, the start before)."""
        send_setpoints(self.streams.values(), k, deadline, mission=self.clock.fixed and k >= 0,
                       boot_ms=int((time.monotonic() - self._boot) * 1000))

    def flush_rows(self, final: bool = False) -> None:
        """Write buffered track/setpoint rows once their mission times are final (``final``:
        the flight is over; without a synchronised start mission time 0 is now)."""
        if final and not self.clock.fixed:
            self.clock.fix(time.monotonic())
        if not self.clock.fixed:
            return
        for vid, tel in self.telemetry.items():
            for row in tel.unwritten():
                t = self.clock.mission_time(row.wall)
                tel.times.append(t)
                self.log.track(vid, (t, *row.pos, *row.vel, row.mode, row.armed))
        for vid, st in self.streams.items():
            for rec in st.sent[st.written:]:
                t = self.clock.mission_time(rec.deadline)
                self.log.setpoint(vid, (self.grid.tick(t), t, self.clock.mission_time(rec.sent), (rec.sent - rec.deadline) * 1e3,
                                        *st.table.logged(rec.mission, rec.row)))
            st.written = len(st.sent)
        self.log.flush()


class Refused(Exception):
    """The flight did not start (bad link, failed checks, arming refused): nothing flew.

    ``failed_checks`` are the pre-flight checks that failed when that was the reason."""

    def __init__(self, reason: str, failed_checks: list[CheckResult] | None = None) -> None:
        super().__init__(reason)
        self.failed_checks = list(failed_checks or [])
