"""The telemetry a flight asks each vehicle for (pure): what the checks, the monitor, the flight log and
the plots read, at the rates they need (issue 25 item 3). Rates in Hz of vehicle time.

Who reads what (``mavlink/link.py`` ``VehicleLink._handle`` fills the vehicle state):

- ``GLOBAL_POSITION_INT``: the tracking samples (monitor, ``track/*.csv``, summary, plots), separation,
  the start and hold checks, the climb. Its rate is :func:`position_rate`.
- ``LOCAL_POSITION_NED``: readiness only (the EKF uses GPS: ``checks.waiting_for``).
- ``GPS_RAW_INT``, ``SYS_STATUS``, ``BATTERY_STATUS``: the pre-flight checks (fix, sensors, pre-arm,
  battery); in flight only the live view's battery figure.
- ``EXTENDED_SYS_STATE``: landed state (takeoff seen, the end's landing, the checks).
- ``ATTITUDE``: roll and pitch of the flight plots (from the ``.tlog``) and the clock map.
- ``VFR_HUD``, ``ATTITUDE_TARGET``: the thrust of the flight plots and of the study's figures; asked for only by a
  flight that logs its attitude and thrust (:attr:`TelemetryPlan.attitude_hz`, ``FlyOptions.attitude_rate``), with
  ``ATTITUDE`` at that rate (:data:`ATTITUDE_STREAMS`).

Two sets: :data:`CHECK_RATES_HZ` from the connection to the pre-flight checks, then (from arming to
the end, :func:`gcs_tau.flight.phases.streams.enter_flight`) :meth:`TelemetryPlan.flight`: the
position at its rate, the check streams down to :data:`IN_FLIGHT_LOW_HZ`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from gcs_tau.core.trajectory import Trajectory
from gcs_tau.flight.rate import ERROR_SHARE, between_setpoints_error

POSITION = "GLOBAL_POSITION_INT"
CHECK_RATES_HZ: dict[str, float] = {
    "GLOBAL_POSITION_INT": 2.0,
    "LOCAL_POSITION_NED": 1.0,
    "GPS_RAW_INT": 1.0,
    "SYS_STATUS": 1.0,
    "BATTERY_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "ATTITUDE": 1.0,
}
"""Before arming: every stream the readiness wait and the pre-flight checks read, each often enough that
a position estimate counts as streaming within ``--link-timeout`` (2 s) with one report lost."""
IN_FLIGHT_LOW_HZ: dict[str, float] = {"LOCAL_POSITION_NED": 0.2, "GPS_RAW_INT": 0.2, "SYS_STATUS": 0.2, "BATTERY_STATUS": 0.2}
"""From arming on: the streams only the checks (and the live view's battery) read."""
POSITION_LADDER_HZ: tuple[float, ...] = (2.0, 4.0, 5.0, 10.0)
"""GLOBAL_POSITION_INT rates (Hz) :func:`position_rate` picks from."""
MIN_SCALE = 0.05
"""The lowest share of the nominal rates a link's telemetry is scaled to (:meth:`TelemetryPlan.scaled`)."""
MIN_POSITION_HZ = 0.5
"""Hz: the slowest GLOBAL_POSITION_INT a scaled flight asks for (the monitor's tracking samples; separation from
vehicles playing on board is judged on their plan, off it by what their latest report was: ``flight.loop.on_plan``)."""
REPORTS_PER_TIMEOUT = 2.5
"""A stream counts as streaming while its last report is younger than this many of its periods (one lost report
and some queueing), or ``--link-timeout`` when that is longer."""
ATTITUDE_STREAMS: tuple[str, ...] = ("ATTITUDE", "VFR_HUD", "ATTITUDE_TARGET")
"""What a flight that logs attitude and thrust asks for at :attr:`TelemetryPlan.attitude_hz` from arming on (into
its ``.tlog``; read back by :func:`gcs_tau.flight.logfolder.read_tlog`): roll, pitch, yaw and their rates;
``VFR_HUD.throttle`` (integer %; ArduCopter: its motors' throttle, ``motors->get_throttle() * 100``); and
``ATTITUDE_TARGET.thrust`` (0-1, not rounded; ArduCopter: its attitude controller's collective throttle demand,
``attitude_control->get_throttle_in()``)."""
SCALED_QUIET: tuple[str, ...] = ("SYSTEM_TIME", "VFR_HUD")
"""What a scaled flight also turns off (nothing reads them; the autopilots send them unasked,
``AutopilotType.unrequested_hz``): SET_MESSAGE_INTERVAL -1, put back (interval 0) at the end."""


def position_rate(trajectories: Sequence[Trajectory], tolerance: float) -> float:
    """GLOBAL_POSITION_INT rate (Hz) in flight: the lowest of :data:`POSITION_LADDER_HZ` at which the
    monitor's extrapolation of a report with its velocity (:func:`gcs_tau.flight.monitor.predicted`)
    stays within :data:`gcs_tau.flight.rate.ERROR_SHARE` of the tracking ``tolerance`` (m) over a report
    period, for a vehicle flying the plan (:func:`gcs_tau.flight.rate.between_setpoints_error`, held
    position and velocity); the top of the ladder when none does."""
    limit = ERROR_SHARE * float(tolerance)
    for hz in POSITION_LADDER_HZ:
        if between_setpoints_error(trajectories, hz, extrapolates=False) <= limit:
            return hz
    return POSITION_LADDER_HZ[-1]


@dataclass(frozen=True)
class TelemetryPlan:
    """The streams of one flight: ``position_hz`` GLOBAL_POSITION_INT in flight (Hz); every rate times
    ``scale`` (a slow link shared by many vehicles, :meth:`scaled`), and ``quiet`` turned off."""

    position_hz: float
    scale: float = 1.0
    quiet: tuple[str, ...] = ()
    attitude_hz: float = 0.0
    """Hz in flight of :data:`ATTITUDE_STREAMS` (attitude and thrust logged for a study of them, ``FlyOptions.attitude_rate``);
    0: ATTITUDE at its check rate, the others not asked for (the default: every flight's bytes stay small)."""

    @property
    def checks(self) -> dict[str, float]:
        """Requested at the connection, up to arming (Hz)."""
        return {name: hz * self.scale for name, hz in CHECK_RATES_HZ.items()}

    @property
    def flight(self) -> dict[str, float]:
        """From arming to the end (Hz): what the budget of the mission counts."""
        rates = {name: hz * self.scale for name, hz in {**CHECK_RATES_HZ, **IN_FLIGHT_LOW_HZ}.items()}
        position = self.position_hz if self.scale >= 1.0 else max(MIN_POSITION_HZ, self.position_hz * self.scale)
        attitude = dict.fromkeys(ATTITUDE_STREAMS, self.attitude_hz * self.scale) if self.attitude_hz > 0 else {}
        return {**rates, **attitude, POSITION: min(position, self.position_hz)}

    def changed(self) -> dict[str, float]:
        """The streams whose rate arming changes, at their flight rate (Hz)."""
        checks = self.checks
        return {name: hz for name, hz in self.flight.items() if hz != checks.get(name)}

    def scaled(self, scale: float) -> TelemetryPlan:
        """The same streams at ``scale`` (clipped to [:data:`MIN_SCALE`, 1]) of their rates (the position in
        flight not below :data:`MIN_POSITION_HZ`), :data:`SCALED_QUIET` off."""
        scale = min(1.0, max(MIN_SCALE, float(scale)))
        quiet = tuple(n for n in SCALED_QUIET if n not in self.flight) if scale < 1.0 else ()
        return TelemetryPlan(self.position_hz, scale, quiet, self.attitude_hz)

    def nominal(self) -> TelemetryPlan:
        """The same streams at their full rates (scale 1, nothing quieted)."""
        return TelemetryPlan(self.position_hz, attitude_hz=self.attitude_hz)

    def report_timeout(self, link_timeout: float, *, in_flight: bool = False) -> float:
        """Vehicle s after which a position estimate no longer counts as streaming: ``link_timeout``, or
        :data:`REPORTS_PER_TIMEOUT` periods of the slower position stream when longer. Before arming (the
        readiness wait) that is GLOBAL_POSITION_INT or LOCAL_POSITION_NED at their check rates; ``in_flight``
        (the monitor: silence, or no position report) GLOBAL_POSITION_INT at its flight rate (a scaled flight:
        a 57600-baud radio of 50 vehicles queues their HEARTBEATs up to ~1 s behind the others' traffic)."""
        checks = self.checks
        hz = self.flight[POSITION] if in_flight else min(checks[POSITION], checks["LOCAL_POSITION_NED"])
        return max(float(link_timeout), REPORTS_PER_TIMEOUT / hz)

    def record(self) -> dict[str, Any]:
        return {"checks_hz": self.checks, "flight_hz": self.flight, "scale": self.scale, "quiet": list(self.quiet)}


def telemetry_plan(trajectories: Sequence[Trajectory], tolerance: float, attitude_hz: float = 0.0) -> TelemetryPlan:
    """The streams a flight of ``trajectories`` with tracking ``tolerance`` (m) asks for; ``attitude_hz``
    (Hz, 0: not logged) :attr:`TelemetryPlan.attitude_hz`."""
    return TelemetryPlan(position_rate(trajectories, tolerance), attitude_hz=float(attitude_hz))
