"""The simulated autopilot fleet (ArduPilot Copter / PX4 personalities on MAVLink 2 over UDP).

Modules: ``dynamics`` (vectorised quadrotor translational dynamics and cascaded
controller), ``autopilot`` (``base``: arming, modes, commands shared by the autopilot
models; ``ardupilot``, ``px4``: each one's rules and failsafes), ``transport`` (one
vehicle's UDP socket with the link faults), ``telemetry`` (what a vehicle sends, and
when), ``endpoint`` (one vehicle's MAVLink endpoint: signing and the answers to what it
receives), ``engine`` (the real-time loop over the whole fleet), ``fleet`` (spawn points
and ``SimFleet``, the engine in its own process), ``child`` (that process's entry
point). Behaviour and sources: ``docs/simulator.md``.

Public API::

    from gcs_tau.sim import SimFleet, VehicleSpawn, spawns_for_plan
"""

from gcs_tau.sim.engine import SimConfig, SimEngine, SimVehicleInfo, VehicleSpawn
from gcs_tau.sim.fleet import DEFAULT_ORIGIN, SimFleet, default_spawns, spawns_for_plan

__all__ = [
    "DEFAULT_ORIGIN",
    "SimConfig",
    "SimEngine",
    "SimFleet",
    "SimVehicleInfo",
    "VehicleSpawn",
    "default_spawns",
    "spawns_for_plan",
]
