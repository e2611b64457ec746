"""Lock-step between ``gcs-tau fly --sim`` and its simulated fleet: the few rules both sides share.

The simulated fleet never runs ahead of the ground station's setpoint stream, as PX4 SITL in
Gazebo's lock-step never runs ahead of its controller. With lock-step on (``SimConfig(lockstep=True)``
and the GCS's :class:`gcs_tau.flight.lockstep.FleetLockstep`, both only in ``fly --sim``):

- every SET_POSITION_TARGET_LOCAL_NED the GCS streams during the mission carries in ``time_boot_ms``
  its **mark**: the vehicle time (ms, the vehicle's own boot clock as the GCS's clock map has it) at
  which it is valid, when it reaches the vehicle (the GCS moves each row on to there). 0 carries none;
- the simulated vehicle acts on each marked setpoint at its mark (an engine that read it late, starved
  on a loaded machine, dates it back; one early waits for it), and the stream's **horizon** is its
  latest mark plus one setpoint period (the spacing of its marks) and :data:`HORIZON_MARGIN` more; behind a
  simulated radio (``fly --sim --sim-radio``) the mark passes through it: a setpoint that waited for the radio's
  channel is acted on (and its horizon reckoned) that much after its mark;
- the fleet steps its one clock only up to the latest horizon of the vehicles being streamed (armed,
  following setpoints, link up); it runs free when none is, and a horizon it has waited at for
  :data:`LOCKSTEP_WAIT` wall s is dropped (a GCS that stopped, crashed or lost its link is silent
  to its vehicles, which then time out as real ones do, :data:`LOCKSTEP_WAIT` later in wall time);
- a GCS that wakes up past its last horizon knows the fleet stood still there since then (up to
  :data:`LOCKSTEP_WAIT`): it moves its mission clock, its vehicle clock maps and its silence
  measures on by as much, and continues with the tick due where the fleet stands (the ones the fleet
  flew past on its horizon's margin, at most two, are skipped: sent, they would pull it back).

Real ArduPilot and PX4 do not read ``time_boot_ms`` of SET_POSITION_TARGET_LOCAL_NED (ArduCopter's
``handle_message_set_position_target_local_ned`` uses frame, mask and fields only; PX4's receiver
stamps the setpoint with its own clock); the GCS marks horizons only against the lock-stepped fleet.
"""

from __future__ import annotations

LOCKSTEP_WAIT = 2.0
"""Wall s the fleet waits at most at a horizon before it takes the stream for stopped (and runs free);
the GCS moves its clocks on by at most as much after a stall (a 1 s stall of a loaded machine is waited for)."""
HORIZON_MARGIN = 0.5
"""Setpoint periods a horizon reaches past the next setpoint's due time: half a period of lateness costs no wait
(a setpoint lost on a lossy link costs a wait of half a period, which the GCS cannot know of; it follows it later
on its clock maps). Every period of margin is one the fleet flies on its last setpoint while the GCS is late: a
PX4 holds it (no extrapolation), and at 1.5 the simulated PX4 fleets of ``sitl_tests/test_fly_ready.py`` beside
two CPU-bound processes aborted 4 flights of 6 at 0.25-0.34 m (40-75 ticks skipped); at 0.5 none of 6, 0.10-0.13 m."""


def horizon(valid_at: float, period: float) -> float:
    """The horizon of a stream whose latest setpoint is valid at ``valid_at``, setpoints ``period`` apart (both in
    the same clock's s: the GCS reckons it on its monotonic clock, the fleet on its sim clock): one period and
    :data:`HORIZON_MARGIN` more."""
    return valid_at + (1.0 + HORIZON_MARGIN) * period
