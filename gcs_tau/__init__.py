"""gcs-tau: plan collision-free 4D trajectories for UAV fleets (tau-H-PSO) and fly them over MAVLink."""

__version__ = "0.1.0"
