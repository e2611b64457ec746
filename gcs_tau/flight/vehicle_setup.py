"""Documented, opt-in vehicle set-up profiles (``gcs-tau tune``): named sets of autopilot parameters
written to vehicles on request, never as a side effect of flying.

``px4-sih``: PX4 1.15 SIH only (the vehicle must have ``SIH_KDV``, a parameter only the
simulator has). Why PX4 SIH's position estimate wanders 0.3-0.5 m RMS even holding a
constant setpoint (measured, ``docs/simulator.md``): SIH simulates its IMU with white noise
of 0.5 / 1.7 / 1.4 m/s^2 (body x / y / z) and 0.14 / 0.07 / 0.03 rad/s at 250 Hz
(``Sih::reconstruct_sensors_signals``), while EKF2 assumes ``EKF2_ACC_NOISE`` 0.35 m/s^2 and
``EKF2_GYR_NOISE`` 0.015 rad/s; and its GPS reports eph 0.9 m and a speed accuracy of
0.4 m/s, more than the 0.2 m / <= 0.16 m/s of noise it adds, so EKF2 weights its GPS
less than the IMU it trusts too much: the estimate drifts, worst on the body y axis (east
when facing north), and the position controller (``MPC_XY_P`` 0.95 /s) follows the drift
with a lag. The profile sets the two noise parameters to SIH's noise (at their maxima,
1.0 and 0.1) and raises the position-controller gains; holding a setpoint the error falls
from ~0.4 m to ~0.1 m RMS. ``px4-defaults`` writes PX4 1.15's defaults of the same
parameters back. ``px4-sih`` also reads SIH's airframe drag (``SIH_KDV`` / ``SIH_MASS``, 1/s) and
prints the ``fly --drag-feed-forward ID=PER_S`` that feeds it forward (:func:`drag_per_mass`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

PX4_1_15_DEFAULTS: dict[str, float] = {
    "EKF2_ACC_NOISE": 0.35, "EKF2_GYR_NOISE": 0.015,
    "MPC_XY_P": 0.95, "MPC_XY_VEL_P_ACC": 1.8, "MPC_XY_VEL_I_ACC": 0.4, "MPC_Z_P": 1.0, "MPC_Z_VEL_P_ACC": 4.0,
}
"""PX4 1.15's defaults of the parameters the profiles change (``parameters.json`` of the build)."""


@dataclass(frozen=True)
class Profile:
    """A named parameter set: ``params`` (name -> value), for ``autopilot``; ``requires`` a
    parameter the vehicle must have (None: any vehicle of that autopilot)."""

    name: str
    autopilot: str
    params: Mapping[str, float]
    requires: str | None
    summary: str
    drag: tuple[str, str] | None = None
    """(linear drag N/(m/s), mass kg) parameters read to print the drag to feed forward (None: none)."""
    hold_note: str = ""
    """Which vehicles it is for and what it changes about holding still, for a refusal that names it as a remedy."""


PROFILES: dict[str, Profile] = {
    "px4-sih": Profile(
        "px4-sih", "px4",
        {"EKF2_ACC_NOISE": 1.0, "EKF2_GYR_NOISE": 0.1,
         "MPC_XY_P": 1.8, "MPC_XY_VEL_P_ACC": 3.0, "MPC_XY_VEL_I_ACC": 1.5, "MPC_Z_P": 1.5, "MPC_Z_VEL_P_ACC": 6.0},
        "SIH_KDV",
        "PX4 SIH: EKF2 IMU noise set to what SIH simulates, tighter position-controller gains", ("SIH_KDV", "SIH_MASS"),
        "the PX4 SIH vehicles: with PX4's default estimator settings their position wanders 0.3-0.5 m, tuned 0.07-0.15 m"),
    "px4-defaults": Profile(
        "px4-defaults", "px4", PX4_1_15_DEFAULTS, None,
        "PX4 1.15's defaults of the parameters px4-sih changes"),
}


def drag_per_mass(kdv: float | None, mass: float | None) -> float | None:
    """Drag per unit mass (1/s) of a linear drag ``kdv`` (N/(m/s)) on ``mass`` (kg); None when unknown or not physical."""
    if kdv is None or mass is None or not (mass > 0 and kdv >= 0 and math.isfinite(kdv / mass)):
        return None
    return float(kdv / mass)
