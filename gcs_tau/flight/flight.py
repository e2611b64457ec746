"""Flying a verified plan over MAVLink: the phases of one flight, in order, and the flight log they leave.

Sequence of :meth:`Flight.run` (each step in :mod:`gcs_tau.flight.phases`): connect
(heartbeat, autopilot, SET_MESSAGE_INTERVAL, home and EKF origin) -> pre-flight checks
of every vehicle -> confirmation -> each autopilot's arming mode (ArduPilot GUIDED), arm all
(one refuses: disarm all, nobody takes off) -> NAV_TAKEOFF to the start altitude -> the start
delivered (PX4: streaming first, then OFFBOARD) -> every vehicle within the hold limit of its
start -> epoch ``start_delay`` ahead -> the plan delivered (:mod:`gcs_tau.flight.delivery`) ->
end action. Any abort condition sends the abort action to every armed vehicle,
retried until acknowledged. Every flight leaves its log folder complete
(:mod:`gcs_tau.flight.log`), also when it is refused, aborted or crashes.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from gcs_tau import __version__
from gcs_tau.core.errors import FlightAborted
from gcs_tau.flight.checks import CheckResult
from gcs_tau.flight.console import Console
from gcs_tau.flight.fleetfile import FleetEntry
from gcs_tau.flight.interrupt import anything_armed, deferred_signals, hold_signals, interrupt_reason
from gcs_tau.flight.log import FlightLog
from gcs_tau.flight.loop import FlightLoop
from gcs_tau.flight.observer import FlightObserver  # live-view hook (issue 28)
from gcs_tau.flight.options import LINK_LOSS_MIN, SETTLE_TIME, FlightLimits, FlyOptions
from gcs_tau.flight.phases.abort import abort
from gcs_tau.flight.phases.budget import check_link_budget
from gcs_tau.flight.phases.climb import arm_and_take_off, climb_to_start
from gcs_tau.flight.phases.connect import connect, set_up
from gcs_tau.flight.phases.end import end
from gcs_tau.flight.phases.mission import fly_mission
from gcs_tau.flight.phases.preflight import preflight
from gcs_tau.flight.phases.streams import RESTORE_TIMEOUT, enter_flight, restore_streams
from gcs_tau.flight.phases.timeout import bound_setpoint_timeouts, restore_setpoint_timeouts
from gcs_tau.flight.rate import RateChoice, choose_rate
from gcs_tau.flight.session import Refused, Session
from gcs_tau.flight.streamrates import TelemetryPlan, telemetry_plan
from gcs_tau.flight.summary import compute_summary, flight_summary, streams_timing, vehicle_summary
from gcs_tau.flight.table import TickGrid
from gcs_tau.flight.vehicle import AbortOutcome, ConnectedVehicle, PlannedVehicle, ReadyVehicle
from gcs_tau.mavlink.autopilots import AUTOPILOTS
from gcs_tau.planning.planfile import Plan
from gcs_tau.planning.verify import Verdict


@dataclass
class FlightResult:
    """Outcome of :func:`fly`: ``status`` completed|aborted|refused|crashed, the exit code,
    the log folder and the summary written to it."""

    status: str
    exit_code: int
    log_dir: Path
    summary: dict[str, Any]
    reason: str | None = None


class Flight:
    """One flight of ``plan`` with ``fleet`` (``{id: FleetEntry}``) logged to ``log_dir``.

    ``confirm(text) -> bool`` is asked after the checks (None: no prompt, like ``--yes``);
    ``verdict`` the plan's verification (its minimum separation sets the default
    tracking limit); ``plan_text`` goes to the log as ``plan.json``; ``extra`` into the
    summary; ``follow_vehicle_clock`` the fleet runs on one clock (the simulated fleet,
    :class:`gcs_tau.flight.session.Session`); ``lockstep`` that clock waits for the setpoint stream (``fly --sim``,
    :mod:`gcs_tau.flight.lockstep`; not with a plan played on board, whose players do not stream). The state the flight reached is kept phase by phase: ``connected``,
    ``ready`` (past the checks), ``loop`` (setpoints flowing), ``aborts``.
    """

    def __init__(
        self,
        plan: Plan,
        fleet: Mapping[str, FleetEntry],
        opts: FlyOptions,
        log_dir: str | Path,
        *,
        signing_key: bytes | None = None,
        confirm: Callable[[str], bool] | None = None,
        console: Console | None = None,
        plan_text: str | None = None,
        verdict: Verdict | None = None,
        extra: Mapping[str, Any] | None = None,
        follow_vehicle_clock: bool = False,
        lockstep: bool = False,
        observer: FlightObserver | None = None,  # live-view hook (issue 28)
    ) -> None:
        self.plan = plan
        self.mission = plan.mission
        trajs = list(plan.trajectories.values())
        tolerance = float(self.mission.tracking_tolerance)
        known = {vid: AUTOPILOTS[e.autopilot] if e.autopilot is not None else None for vid, e in fleet.items() if vid in plan.trajectories}
        self.rate_choice: RateChoice = choose_rate(trajs, tolerance, known, opts.rate)
        """the fleet's setpoint rate: ``--rate``, else chosen from the plan (:mod:`gcs_tau.flight.rate`)"""
        self.streams: TelemetryPlan = telemetry_plan(trajs, tolerance, opts.attitude_rate)
        self.opts = opts = replace(opts, rate=self.rate_choice.rate_hz)
        self.log_dir = Path(log_dir)
        self.signing_key = signing_key
        self.confirm = confirm
        self.console = console or Console()
        self.plan_text = plan_text
        self.extra = dict(extra or {})
        self.planned = {vid: PlannedVehicle.of(vid, fleet[vid], tr) for vid, tr in plan.trajectories.items()}
        self.t_end = float(max(tr.t_end for tr in plan.trajectories.values()))
        self.arrival_time = float(self.mission.arrival_time)
        self.stream_until = max(self.t_end, self.arrival_time) + SETTLE_TIME
        """Mission s: the plan is streamed (the goal held after its end) until then."""
        self.plan_min_separation = float(verdict.min_separation.value) if verdict is not None else None
        self.limits = FlightLimits.of(opts, float(self.mission.tracking_tolerance))
        self.follow_vehicle_clock = follow_vehicle_clock
        self.lockstep = lockstep
        self.observer = observer  # live-view hook (issue 28)
        self.status = "running"
        self.reason: str | None = None
        self.connected: dict[str, ConnectedVehicle] = {}
        self.failed_checks: list[CheckResult] = []
        self.ready: dict[str, ReadyVehicle] = {}
        self.loop: FlightLoop | None = None
        self.aborts: dict[str, AbortOutcome] = {}
        self.on_board: list[str] = []
        """the vehicles asked to play on board (``--playback onboard``, ``playback:``)"""
        self.abort_time: float | None = None
        """Mission time (s) of the abort, once the epoch was fixed (the summary measures up to it)."""
        self._started_unix = time.time()

    def _open(self, log_dir: Path) -> tuple[FlightLog, Session]:
        """The flight's log folder (its plan, a first summary, the start events) and its session."""
        log = FlightLog(log_dir, list(self.planned))
        wanted = {vid: self.opts.playback or v.entry.playback for vid, v in self.planned.items()}
        s = Session(self.mission, list(self.planned), self.opts, log, self.console, self.signing_key, limits=self.limits,
                    follow_vehicle_clock=self.follow_vehicle_clock, streams=self.streams,
                    lockstep=self.lockstep and self.follow_vehicle_clock and "onboard" not in wanted.values())
        s.observer = self.observer  # live-view hook (issue 28)
        self.on_board = [vid for vid, w in wanted.items() if w == "onboard"]
        if "onboard" in wanted.values():
            from gcs_tau.flight.onboard import OnboardPlayback

            s.delivery = OnboardPlayback(s.streamer, wanted, s.hub, s.wait, lambda name, vid, text: s.event(name, vid, say=text),
                                         link_loss=self.opts.on_link_loss,
                                         link_loss_after=max(LINK_LOSS_MIN, self.opts.link_timeout))
        if self.plan_text is not None:
            log.write_plan_text(self.plan_text)
        log.write_summary(self._summary(s))
        s.event("start", say=f"gcs-tau fly: mission {self.mission.name!r}, {len(self.planned)} vehicles, log {self.log_dir}",
                mission=self.mission.name, options=self._options(), version=__version__, **self.extra)
        unknown = any(e.autopilot is None for e in self.planned_entries())
        s.event("setpoint rate", say=f"  {'autopilots not known yet (chosen again once connected): ' if unknown else ''}{self.rate_choice.reason()}",
                **self.rate_choice.record())
        flight_hz = self.streams.flight
        s.event("telemetry", say="  telemetry in flight: " + ", ".join(f"{n} {hz:g} Hz" for n, hz in flight_hz.items()),
                **self.streams.record())
        return log, s

    def run(self) -> FlightResult:
        """Fly; always leaves the log folder complete. Never raises FlightAborted."""
        with deferred_signals() as held:  # a signal now is handled below, once the log is set up
            log, s = self._open(self.log_dir)
        crashed: BaseException | None = None
        try:
            held.deliver()
            self._phases(s)
            self.status = "completed"
        except FlightAborted as err:
            self._abort(s, err.reason)
        except KeyboardInterrupt as err:  # [issue 26 hook] Ctrl-C, SIGTERM, SIGHUP: refused before arming, else an abort
            if anything_armed(self.ready):
                self._abort(s, interrupt_reason(err))
            else:
                self._refuse(s, Refused(f"{interrupt_reason(err)} before arming: no vehicle was armed"))
        except Refused as err:
            self._refuse(s, err)
        except Exception as err:  # a bug or an I/O failure: still abort cleanly, then re-raise
            crashed = err
            try:
                self._abort(s, f"internal error: {type(err).__name__}: {err}")
            finally:
                self.status = "crashed"
        finally:
            # [issue 26 hook] a signal now (a second one, or the first after the end) does not cut the log short
            with hold_signals(lambda label: self.console.line(f"{label}: the flight log is being finished, not cut short, please wait")):
                self.console.done()
                try:
                    try:
                        restore_setpoint_timeouts(s, self.connected, RESTORE_TIMEOUT)
                    except Exception as err:  # a broken link: the log still gets finished
                        s.event("setpoint timeout restored", error=f"{type(err).__name__}: {err}")
                    try:
                        restore_streams(s, self.connected)
                    except Exception as err:  # a broken link: the log still gets finished
                        s.event("streams restored", error=f"{type(err).__name__}: {err}")
                    s.flush_rows(final=True)
                    if s.forward is not None:
                        s.event("forward", outputs=s.forward.counts())
                    summary = self._summary(s)
                    log.write_summary(summary)
                    s.event("log closed", status=self.status)
                finally:
                    gc.unfreeze()
                    log.close()
                    s.hub.close()
                    if s.forward is not None:
                        s.forward.close()
        if crashed is not None:
            raise crashed
        code = 0 if self.status == "completed" else 1
        return FlightResult(self.status, code, self.log_dir, summary, self.reason)

    def _phases(self, s: Session) -> None:
        check_link_budget(s, self.planned, on_board=self.on_board)
        self.connected = connect(s, self.planned)
        self._settle_rate(s)
        set_up(s, self.connected)
        self.ready = preflight(s, self.connected, stream_until=self.stream_until, confirm=self.confirm)
        bound_setpoint_timeouts(s, self.ready)
        enter_flight(s, self.ready)
        arm_and_take_off(s, self.ready)
        self.loop = FlightLoop(s, self.ready, arrival_time=self.arrival_time,
                               measure_until=max(self.t_end, self.arrival_time))
        climb_to_start(self.loop)
        fly_mission(self.loop, self.stream_until)
        end(self.loop)

    def _settle_rate(self, s: Session) -> None:
        """A rate chosen from the plan chosen again for the autopilots the HEARTBEATs told (before connecting an
        unknown one counted as the one that needs most, or the fleet file named another): when it differs, the
        tick grid takes it (nothing streamed yet) and the link budget is checked again (``Refused`` over it)."""
        if self.rate_choice.source != "plan":
            return
        found = {vid: AUTOPILOTS[c.autopilot] if c.autopilot is not None else None for vid, c in self.connected.items()}
        again = choose_rate(list(self.plan.trajectories.values()), float(self.mission.tracking_tolerance), found)
        if again.rate_hz == self.rate_choice.rate_hz:
            if self.on_board:  # the autopilots known: who plays on board (a PX4 vehicle is streamed)
                check_link_budget(s, self.planned, found, on_board=self.on_board)
            return
        self.rate_choice = again
        self.opts = s.opts = replace(self.opts, rate=again.rate_hz)
        s.streamer.grid = TickGrid(again.rate_hz)
        s.event("setpoint rate", say=f"  the autopilots known: {again.reason()}", **again.record())
        check_link_budget(s, self.planned, found, on_board=self.on_board)

    def planned_entries(self) -> list[FleetEntry]:
        """The fleet entries of the plan's vehicles."""
        return [v.entry for v in self.planned.values()]

    def _options(self) -> dict[str, Any]:
        """The flight's options as recorded (``rate`` the one flown) and how the rate was chosen (``rate_choice``)."""
        return {**asdict(self.opts), "rate_choice": self.rate_choice.record()}

    def _refuse(self, s: Session, err: Refused) -> None:
        self.status = "refused"
        self.reason = str(err)
        self.failed_checks = err.failed_checks
        s.event("refused", reason=self.reason, say=f"refused: {self.reason}")

    def _abort(self, s: Session, reason: str) -> None:
        self.status = "aborted"
        self.reason = reason
        if s.clock.fixed:
            s.stamp_rows()  # the samples received so far keep the mission times the monitor judged
            self.abort_time = s.clock.mission_time()
        self.aborts = abort(s, reason, self.connected, self.ready, self.loop)

    def _summary(self, s: Session) -> dict[str, Any]:
        started = s.delivery.started
        if started and self.status != "running":
            tracks = {vid: s.telemetry[vid].track() for vid in self.planned}
            flown = compute_summary(tracks, {vid: v.traj for vid, v in self.planned.items()}, self.arrival_time,
                                    max(self.t_end, self.arrival_time), until=self.abort_time)
        else:
            flown = {"vehicles": {}, "arrival_spread": None, "min_separation": None}
        period = s.clock.wall_span(s.streamer.grid.period)
        vehicles = {}
        traffic, links = s.traffic_figures()
        for vid, v in self.planned.items():
            r, c = self.ready.get(vid), self.connected.get(vid)
            vehicles[vid] = vehicle_summary(
                v, link=s.links.get(vid), autopilot=r.autopilot if r is not None else (c.autopilot if c is not None else None),
                stream=s.streamer.targets.get(vid), period=period, flown=flown["vehicles"].get(vid, {}), abort=self.aborts.get(vid),
                signing=self.signing_key is not None, traffic=traffic.get(vid))
        return flight_summary(
            self.status, self.reason, mission=self.mission.name, options=self._options(), started_unix=self._started_unix,
            running=self.status == "running", abort_mission_time=self.abort_time, frame=self.mission.frame,
            arrival_time=self.arrival_time, safe_distance=float(self.mission.safe_distance),
            plan_min_separation=self.plan_min_separation, tracking_limit=self.limits.tracking,
            signing=self.signing_key is not None, failed_checks=[asdict(c) for c in self.failed_checks],
            arrival_spread=flown["arrival_spread"], min_separation=flown["min_separation"],
            setpoint_timing={**streams_timing(list(s.streamer.targets.values()), period),
                             "skipped_ticks": s.streamer.skipped,
                             "clock_held_back_s": self.loop.clock_lag if self.loop is not None else 0.0,
                             **({"lockstep_waits": s.lockstep.waits, "lockstep_wait_s": s.lockstep.held} if s.lockstep is not None else {})},
            vehicles=vehicles, links=links, **self._onboard_record(s), **self.extra)

    @staticmethod
    def _onboard_record(s: Session) -> dict[str, Any]:
        """``onboard``: per vehicle played on board, what went on board and when it started (docs/onboard.md)."""
        record = getattr(s.delivery, "record", None)
        return {"onboard": record()} if record is not None else {}


def log_refusal(log_dir: str | Path, *, mission: str | None, reason: str, opts: FlyOptions | None = None,
                extra: Mapping[str, Any] | None = None) -> FlightResult:
    """The log folder of a flight refused before any vehicle was connected (the plan does not
    verify, was edited, or no collision-free plan was found): ``summary.json`` with status
    ``refused`` and the reason, and ``events.jsonl`` (start, refused, log closed). Nothing
    else: nothing was connected or sent."""
    root = Path(log_dir)
    summary = flight_summary("refused", reason, mission=mission, options=asdict(opts) if opts is not None else None,
                             started_unix=time.time(), **dict(extra or {}))
    with FlightLog(root, []) as log:
        log.event("start", mission=mission, version=__version__, **dict(extra or {}))
        log.event("refused", reason=reason)
        log.write_summary(summary)
        log.event("log closed", status="refused")
    return FlightResult("refused", 1, root, summary, reason)


def fly(
    plan: Plan,
    fleet: Mapping[str, FleetEntry],
    opts: FlyOptions,
    log_dir: str | Path,
    **kw: Any,
) -> FlightResult:
    """Fly ``plan`` with the vehicles of ``fleet``; see :class:`Flight` (keyword arguments).
    The plan must verify: refusing one that does not is the caller's job
    (:func:`gcs_tau.planning.flyable.prepare_plan`)."""
    return Flight(plan, fleet, opts, log_dir, **kw).run()
