"""How the plan reaches the vehicles past the checks: the seam the phases fly through.

A delivery is prepared per vehicle before arming, sends each vehicle its start while it climbs
(:meth:`PlanDelivery.hold_start`), starts the plan at the synchronised epoch
(:meth:`PlanDelivery.start_mission`), is driven by the flight loop (:meth:`PlanDelivery.tick`,
:meth:`PlanDelivery.pump`) and stops per vehicle at the end or an abort. Streaming setpoints from
the ground station (:class:`gcs_tau.flight.streaming.SetpointStreamer`) is the one implementation
today; another way of flying (a plan played on board, several vehicles on one link) is another
class beside it, not a branch in the phases (docs/architecture.md, "flight/").
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Literal, Protocol

if TYPE_CHECKING:
    from gcs_tau.core.trajectory import Trajectory
    from gcs_tau.flight.clock import MissionClock
    from gcs_tau.flight.setpoints import VehicleFrame
    from gcs_tau.mavlink.autopilots import AutopilotType
    from gcs_tau.mavlink.hub import LinkHub
    from gcs_tau.mavlink.link import VehicleLink


class PlanDelivery(Protocol):
    """What the phases ask of the way the plan reaches the vehicles (times: mission s on ``clock``)."""

    clock: MissionClock
    started: bool
    """True once :meth:`start_mission` fixed the epoch."""

    def prepare(self, vid: str, link: VehicleLink, traj: Trajectory, vframe: VehicleFrame, *, autopilot: AutopilotType,
                yaw: float | Literal["track"], until: float, drag: float = 0.0) -> None:
        """Make ``traj`` ready to reach vehicle ``vid`` until mission time ``until`` (before arming)."""

    def begin(self) -> None:
        """The flight loop starts: from now on :meth:`tick` delivers."""

    def hold_start(self, vid: str) -> None:
        """Vehicle ``vid`` is near its start: hold it there until the mission starts."""

    def delivering(self, vid: str) -> bool:
        """Whether vehicle ``vid`` is being given its start or its plan now."""

    def start_mission(self, delay: float) -> None:
        """Fix the epoch (mission time 0) ``delay`` vehicle s from now; each vehicle flies its plan from it."""

    def follow(self, lag: float) -> None:
        """The vehicles' clock fell ``lag`` wall s behind: move the epoch later by as much."""

    def tick(self, now: float) -> bool:
        """Do what is due at monotonic time ``now``; True when something was sent."""

    def pump(self, hub: LinkHub, longest: float = 0.01) -> None:
        """Handle link traffic until the next :meth:`tick` is due (at most ``longest`` wall s)."""

    def next_due(self) -> float | None:
        """Monotonic s at which :meth:`tick` has something due next (None: nothing scheduled), so that the
        flight loop does its other work where it does not delay a tick."""

    def vehicle_time(self, vid: str, boot_s: float) -> float | None:
        """Mission s at vehicle ``vid``'s own time ``boot_s`` (s since its boot) when it flies the plan on
        its own clock (on board), else None (the GCS's mission clock dates its samples)."""

    def autonomous(self, vid: str) -> bool:
        """Whether vehicle ``vid`` flies its plan now without the link (its silence is not a reason to abort the fleet)."""

    def stop(self, vid: str) -> None:
        """Vehicle ``vid`` gets nothing more (it switched to its end or abort mode)."""

    def setpoint_rows(self) -> Iterator[tuple[str, tuple[float, ...]]]:
        """``(vehicle, row)`` of the setpoint log not yet handed out (once the epoch is fixed)."""
