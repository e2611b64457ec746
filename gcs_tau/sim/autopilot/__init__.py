"""The simulated autopilots: ``base`` (what they share), ``ardupilot`` (ArduPilot Copter), ``px4`` (PX4)."""
