"""The mission: the synchronised start (epoch ``start_delay`` ahead, on the tick grid), then the plan streamed;
TIMESYNC slower from :data:`IN_FLIGHT_SYNC_AT` on (:data:`gcs_tau.mavlink.port.TIMESYNC_FLIGHT_PERIOD`)."""

from __future__ import annotations

import time

from gcs_tau.flight.loop import FlightLoop
from gcs_tau.flight.onboard import EPOCH_MEASURE

IN_FLIGHT_SYNC_AT = EPOCH_MEASURE
"""Mission s from which every link asks TIMESYNC at its in-flight period: the on-board players' start has
been measured against their clocks (:data:`gcs_tau.flight.onboard.EPOCH_MEASURE`) with the 1 s answers."""


def fly_mission(loop: FlightLoop, stream_until: float) -> None:
    """Fix the epoch ``start_delay`` vehicle s ahead on the current tick grid, wait for it,
    then stream the plan with the tracking monitor on until mission time ``stream_until`` (TIMESYNC at its
    in-flight period from :data:`IN_FLIGHT_SYNC_AT` on)."""
    s = loop.s
    loop.after_tick()
    s.phase = "start"
    s.delivery.start_mission(s.opts.start_delay)
    ahead = -s.clock.mission_time()  # the delivery may need longer than start_delay (start files for a big fleet on board)
    s.event("epoch", say=f"synchronised start in {ahead:.3g} s", epoch_unix=time.time() + s.clock.wall_span(ahead))
    # the climb's rows (0.06-0.23 s of writes at 200 vehicles) now, in pieces each right after a tick: left to the loop,
    # the first follow of a lagging fleet's clock would write them whole before a tick
    while not s.flush_rows(until=loop.flush_until()):
        loop.after_tick()
    loop.run(lambda: s.clock.mission_time() >= 0.0, max(s.opts.start_delay, ahead) + 5.0, "synchronised start")
    s.phase = "mission"
    loop.watch(tracking=True)
    s.event("mission start", say="mission started")
    s.mark_traffic("mission start")
    loop.run(lambda: s.clock.mission_time() >= min(IN_FLIGHT_SYNC_AT, stream_until), stream_until + 10.0, "mission")
    for port in s.ports.values():
        port.timesync_in_flight()
    loop.run(lambda: s.clock.mission_time() >= stream_until, stream_until + 10.0, "mission")
    s.mark_traffic("mission complete")
    s.event("mission complete", say=f"mission complete at t = {s.clock.mission_time():.1f} s")
