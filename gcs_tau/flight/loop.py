"""The flight loop once setpoints flow: due ticks sent, links pumped, the monitor and the status line.

Time on a loaded machine. Everything the loop judges is in vehicle time, and a stall of the
GCS or of the simulator must not look like a vehicle problem:

- before the monitor judges, the links are drained: after a GCS stall the messages that
  arrived meanwhile are read first, so a vehicle is never taken for silent because the GCS
  did not look;
- a fleet on one clock (the simulated fleet, ``follow_vehicle_clock`` of the session) has its silences and
  timeouts measured on that clock (the newest ``time_boot_ms`` the fleet reported), so a
  starved simulator, whose clock stops, is not a lost link; a vehicle silent while the
  others report is measured against them, and the whole fleet silent on the wall clock, as
  a real link (real vehicles: wall time is vehicle time, nothing changes);
- the mission clock follows the fleet's clock when it falls behind (:meth:`FlightLoop._follow_vehicle_clock`)
  and the tick stream continues from where the vehicles are, without a gap; a lock-stepped fleet's waits
  for a late GCS are moved on by the streamer at once (:mod:`gcs_tau.flight.lockstep`) and not followed twice.
"""

from __future__ import annotations

import gc
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager

import numpy as np

from gcs_tau.core.errors import FlightAborted
from gcs_tau.core.trajectory import Trajectory
from gcs_tau.flight.monitor import Assessment, Sample, assess, tracking_errors
from gcs_tau.flight.session import Session
from gcs_tau.flight.timeslice import short_slice
from gcs_tau.flight.vehicle import ReadyVehicle
from gcs_tau.flight.wording import disarmed_in_flight, left_mode

MONITOR_PERIOD = 0.1
"""Vehicle seconds between two runs of the monitor (at most 0.05 wall s)."""
ROW_FLUSH_PERIOD = 0.25
"""Wall seconds between two writes of the buffered rows to the log."""
CLOCK_STEP = 0.001
"""Wall s: the mission clock follows the fleet's clock when they differ by more than this."""
ROOM = 0.002
"""Wall s: the least time before the next tick in which the monitor starts (else it runs just after that tick)."""
FLUSH_LONGEST = 0.02
"""Wall s one row flush runs at most (the rest waits for the next, :data:`ROW_FLUSH_PERIOD` later): the links are not
read meanwhile. 80 ms of writes a second, more than 200 vehicles' setpoint rows at 20 Hz take (about 10 us a row)."""
BUSY_KEPT = 8
"""Runs of the monitor whose wall times the room before a tick is judged by (the longest of them): more than one row
flush period's (:data:`ROW_FLUSH_PERIOD`), so that a run that flushes the rows is reckoned with when the last did not."""


@contextmanager
def _collector_held() -> Iterator[None]:
    """Python's garbage collector off its own schedule while the loop runs: its collections over a flight's
    objects (200 vehicles' telemetry and setpoint records) paused the loop for up to 22 ms (the middle
    generation) and 68 ms (a full one), past a tick's deadline. Everything alive at the start is frozen (never
    scanned); the loop collects the youngest generation itself in its room after a tick, and what outlives
    that (cycles are rare: messages and records are freed by their reference counts) is frozen too when the loop
    returns: a phase's own steps between two runs, with the collector back on, scan only what they make (a run's
    records left in the older generations, unfrozen, cost a middle collection of 12 ms and a full one of 70 ms there,
    under a tick's deadline). The flight unfreezes everything once it ends (:meth:`gcs_tau.flight.flight.Flight.run`)."""
    enabled = gc.isenabled()
    gc.disable()
    gc.freeze()
    try:
        yield
    finally:
        gc.freeze()
        if enabled:
            gc.enable()


def on_plan(sample: Sample, traj: Trajectory, t: float) -> Sample:
    """Where a vehicle playing its plan on board is at mission time ``t``: the plan there, off it by what its
    latest ``sample`` was off it (its position reported slowly over a shared radio: a report 1 s old moved on with
    its velocity alone misses 1 m at the plan's 2 m/s^2, which the separation check would take for a conflict)."""
    now = max(t, sample.t)
    p, v, _ = traj.state(np.array([sample.t, now]))
    return Sample(now, p[1] + (sample.pos - p[0]), v[1])


class FlightLoop:
    """Streams the tick grid to ``vehicles`` (every vehicle of the flight, past the checks).

    :meth:`run` pumps the links, sends each due tick, follows the vehicles' clock (with
    ``follow_vehicle_clock`` of the session), runs the monitor (abort: ``FlightAborted``) and the status
    line until a condition holds; the monitor and the log flush run where they delay no tick (just after
    one, or when the next is due later than twice what they took). ``watch_modes``: a vehicle leaving its offboard mode or
    disarming in flight aborts; ``watch_tracking``: the tracking error of every track sample
    with a mission time in ``[0, measure_until]`` is checked against ``tracking_limit`` (the
    range the summary reports). ``started`` once the synchronised start fixed the epoch;
    ``clock_lag`` vehicle seconds the mission clock was held back to follow the vehicles.
    Creating the loop starts the session's plan delivery (:meth:`PlanDelivery.begin`).
    """

    def __init__(self, s: Session, vehicles: Mapping[str, ReadyVehicle], *, arrival_time: float,
                 measure_until: float | None = None) -> None:
        self.s = s
        self.vehicles = vehicles
        s.delivery.begin()
        self.arrival_time = arrival_time
        self.measure_until = arrival_time if measure_until is None else measure_until
        self.watch_modes = True
        self.watch_tracking = False
        self.clock_lag = 0.0
        self._ref_offset: float | None = None
        self._waits_seen = 0.0
        self._last_flush = time.monotonic()
        self._busy: deque[float] = deque([0.0], maxlen=BUSY_KEPT)
        """wall s the monitor and the row flush took the last :data:`BUSY_KEPT` times they ran"""
        self._assessed = dict.fromkeys(vehicles, 0)
        self._lost: set[str] = set()
        """vehicles flying on without the link whose silence was said (:meth:`_autonomous_silences`)"""

    def run(self, until: Callable[[], bool], timeout: float | None, what: str) -> None:
        """Loop until ``until()``; ``FlightAborted`` after ``timeout`` vehicle s (None: never),
        measured on the fleet's clock (:meth:`Session.vehicle_clock`). The loop's thread runs on a short time slice
        (:func:`gcs_tau.flight.timeslice.short_slice`: woken for a tick, it preempts at once on a busy machine)."""
        with _collector_held(), short_slice():
            self._run(until, timeout, what)

    def _run(self, until: Callable[[], bool], timeout: float | None, what: str) -> None:
        s = self.s
        vehicle_now = s.vehicle_clock()
        limit = None if timeout is None else vehicle_now() + timeout
        next_monitor = 0.0
        while True:
            self._follow_vehicle_clock()
            sent = s.delivery.tick(time.monotonic())
            now = time.monotonic()
            # the rest waits for a moment where it delays no tick: just after one, or with room before the next
            if now >= next_monitor and (sent or self._room(now)):
                next_monitor = now + min(0.05, s.clock.wall_span(MONITOR_PERIOD))
                s.hub.pump(0.0)  # read what arrived while we were away before judging anyone silent
                self._monitor()
                if until():
                    return
                if now - self._last_flush >= ROW_FLUSH_PERIOD:
                    self._last_flush = now
                    s.flush_rows(until=self.flush_until())
                if limit is not None and vehicle_now() >= limit:
                    raise FlightAborted(f"timeout: {what} not done within {timeout:g} s")
                gc.collect(0)  # the garbage collector's turn (the youngest objects), where it delays no tick
                self._busy.append(time.monotonic() - now)
            s.delivery.pump(s.hub)

    def _room(self, now: float) -> bool:
        """Whether the monitor (and the row flush) can run at monotonic ``now`` without delaying the next tick:
        none is scheduled, or it is due later than twice the longest they took in their last :data:`BUSY_KEPT` runs
        (at least :data:`ROOM`)."""
        due = self.s.delivery.next_due()
        return due is None or due - now >= max(ROOM, 2.0 * max(self._busy))

    def flush_until(self) -> float:
        """Monotonic s at which the row flush stops (the rest waits for the next): after :data:`FLUSH_LONGEST` at most,
        half the time left before the next tick's build and at least :data:`ROOM` before it (no tick scheduled: after
        :data:`FLUSH_LONGEST`)."""
        now = time.monotonic()
        due = self.s.delivery.next_due()
        if due is None:
            return now + FLUSH_LONGEST
        return now + max(0.0, min(FLUSH_LONGEST, (due - now) / 2.0, due - now - ROOM))

    def after_tick(self) -> None:
        """Stream until a tick has gone out (at once when none is scheduled): what the caller does next, at once for
        the whole fleet (a command to every vehicle, the rows of a phase written), then has the time up to the next
        tick's and does not delay it (at 200 vehicles such a step takes tens of ms)."""
        s = self.s
        if s.delivery.next_due() is None:
            return
        with short_slice():
            while not s.delivery.tick(time.monotonic()):
                s.delivery.pump(s.hub)

    def watch(self, *, modes: bool | None = None, tracking: bool | None = None) -> None:
        """Turn the monitor's mode watch (``modes``) or tracking watch (``tracking``) on or off."""
        if modes is not None:
            self.watch_modes = modes
        if tracking is not None:
            self.watch_tracking = tracking

    def _follow_vehicle_clock(self) -> None:
        """With ``follow_vehicle_clock`` of the session: when the vehicles' clock (the median of their clock
        maps' offsets) has fallen behind (a simulator starved for longer than it catches up
        pauses its clock), move the epoch later by as much, so that setpoints continue from
        where the vehicles are instead of running ahead of them; the next tick is then the one
        due on the moved clock (no gap: the vehicles get their setpoints on their time). The
        offsets only follow messages read promptly (:class:`gcs_tau.flight.clock.VehicleClockMap`),
        so a GCS that was not reading does not move the clock."""
        s = self.s
        if not s.follow_vehicle_clock:
            return
        if s.lockstep is not None:  # a lock-stepped fleet's waits for the GCS: the mission clock and the maps moved on already
            if self._ref_offset is not None:
                self._ref_offset += s.lockstep.held - self._waits_seen
            self._waits_seen = s.lockstep.held
        offs = [o for o in (s.telemetry[v].clockmap.offset for v in self.vehicles) if o is not None]
        if not offs:
            return
        ref = float(np.median(offs))
        if self._ref_offset is None or ref < self._ref_offset:
            self._ref_offset = ref if self._ref_offset is None else self._ref_offset
            return
        lag = ref - self._ref_offset
        if lag > CLOCK_STEP:
            s.flush_rows()  # rows written so far keep the mission times they had
            s.delivery.follow(lag)
            self._ref_offset = ref
            self.clock_lag += lag * s.opts.speedup

    def _tracking(self) -> dict[str, float]:
        """The largest tracking error of each vehicle over its track samples not assessed yet
        (those with a mission time in ``[0, measure_until]``, as the summary measures)."""
        s = self.s
        out: dict[str, float] = {}
        if not s.clock.fixed:
            return out
        s.stamp_rows()
        for vid, v in self.vehicles.items():
            tel = s.telemetry[vid]
            start, stop = self._assessed[vid], len(tel.times)
            if not self.watch_tracking:
                while start < stop and tel.times[start] < 0.0:  # before the mission: nothing to measure
                    start += 1
                self._assessed[vid] = start
                continue
            self._assessed[vid] = stop
            t = np.asarray(tel.times[start:stop])
            sel = (t >= 0.0) & (t <= self.measure_until)
            if sel.any():
                pos = np.array([r.pos for r in tel.rows[start:stop]], float)[sel]
                out[vid] = float(tracking_errors(t[sel], pos, v.plan.traj).max())
        return out

    def _monitor(self) -> None:
        s = self.s
        now = time.monotonic()
        t = s.clock.mission_time(now)
        samples: dict[str, Sample] = {}
        for v in self.vehicles.values():
            latest = s.telemetry[v.id].latest
            if latest is not None and (v.took_off or s.delivery.delivering(v.id)):
                samples[v.id] = on_plan(latest, v.plan.traj, t) if s.delivery.autonomous(v.id) else latest
        flying = [v.id for v in self.vehicles.values() if v.took_off]
        silent = s.silences(flying, now)
        timeout = s.streams.report_timeout(s.opts.link_timeout, in_flight=True)  # longer with telemetry scaled to a slow shared link
        # no position while it still speaks (heard within half the timeout); else it is silent, not unreported
        unreported = {v: t for v, t in s.unreported(flying, now).items() if silent.get(v, 0.0) < timeout / 2}
        for vid in [v for v in unreported if s.delivery.autonomous(v)]:  # playing on board: unmonitored is unheard
            silent[vid] = max(silent.get(vid, 0.0), unreported.pop(vid))
        self._autonomous_silences(silent, timeout)
        for vid in self._lost:  # where it was when last heard is not where it is: no separation from it
            samples.pop(vid, None)
        modes: dict[str, str] = {}
        if self.watch_modes:
            for v in self.vehicles.values():
                if v.offboard and not v.link.in_mode(v.ap.offboard_mode):
                    modes[v.id] = left_mode(v.ap.offboard_mode, v.link.state.mode)
                elif v.took_off and not v.link.state.armed:
                    modes[v.id] = disarmed_in_flight(v.link.state.mode)
        a = assess(t, samples, self._tracking(), silent_for=silent, unreported_for=unreported, mode_problems=modes,
                   safe_distance=float(s.mission.safe_distance), tracking_limit=s.limits.tracking,
                   link_timeout=timeout, tracking_from=s.limits.tracking_from)
        self._display(a)
        if a.abort is not None:
            raise FlightAborted(a.abort)

    def _autonomous_silences(self, silent: dict[str, float], timeout: float) -> None:
        """Take out of ``silent`` the vehicles flying on without the link (on-board playback; their silence
        is the longer of unheard and no position reported): a silence of one is said once ("link lost") and
        its end ("link back"), not a reason to abort the fleet; ``timeout`` (vehicle s) the monitor's for a report."""
        s = self.s
        for vid in [v for v in silent if s.delivery.autonomous(v)]:
            gone = silent.pop(vid) > timeout
            if gone and vid not in self._lost:
                self._lost.add(vid)
                s.event("link lost", vid, say=f"  {vid}: no position heard for more than {timeout:g} s: it plays its plan on "
                                              f"board (--on-link-loss {s.opts.on_link_loss}); the fleet flies on")
            elif not gone and vid in self._lost:
                self._lost.discard(vid)
                s.event("link back", vid, say=f"  {vid}: heard again")

    def _display(self, a: Assessment) -> None:
        s = self.s
        parts = [f"[{s.phase}]"]
        if s.clock.fixed:
            parts.append(f"t={a.t:6.1f}/{self.arrival_time:g} s")
        if a.errors:
            parts.append(f"on track {a.on_track}/{len(self.vehicles)}")
        if a.worst is not None:
            parts.append(f"worst error {a.worst[1]:.2f} m ({a.worst[0]})")
        if a.min_sep is not None:
            parts.append(f"min sep {a.min_sep[0]:.2f} m ({a.min_sep[1][0]}-{a.min_sep[1][1]})")
        ages = [v.link.heartbeat_age() * s.opts.speedup for v in self.vehicles.values()]
        if ages:
            parts.append(f"hb age max {max(ages):.1f} s")
        traffic = s.traffic_status()
        if traffic:
            parts.append(traffic)
        s.console.status("  ".join(parts))
        if s.observer is not None:  # live-view hook (issue 28): returns at once but at its own rate
            s.observer.status(self, a)
