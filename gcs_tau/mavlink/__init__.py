"""The MAVLink layer shared by the ground station (``gcs_tau.flight``) and the simulator (``gcs_tau.sim``).

Modules: ``dialect`` (the one pymavlink import, MAVLink 2; ``message_id``), ``modes``
(ArduPilot Copter / PX4 mode numbers), ``messages`` (SET_POSITION_TARGET_* type masks and
builders), ``signing`` (MAVLink 2 signing secrets and timestamps), ``connection``
(pymavlink connection strings), ``tlog`` (telemetry logs), ``state`` (what the GCS knows
about a vehicle), ``link`` (the GCS side of one vehicle link: heartbeats, commands with
ACK/retry, stream requests), ``hub`` (one thread driving every link of a fleet).
"""
