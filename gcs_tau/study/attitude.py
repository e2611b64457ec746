"""Attitude and thrust when flown: per vehicle-flight figures from what the vehicle reported
(ATTITUDE, VFR_HUD and ATTITUDE_TARGET, logged in its ``.tlog`` at ``FlyOptions.attitude_rate``; read back by
:func:`gcs_tau.flight.logfolder.read_tlog`), the paper's Figs. 14-15 measured in flight (pure numpy).

Per vehicle-flight (:func:`attitude_figures`; mission clock, the mission ``[0, T]``):

- ``roll_peak``, ``pitch_peak``: the largest |roll| and |pitch| (deg);
- ``tilt_start``: the largest tilt from level, ``acos(cos roll cos pitch)``, over the first
  :data:`gcs_tau.study.flown.ACCEL_START_WINDOW` s (deg; the window of the flown ``accel_start``: tau-G's
  acceleration step at the start tilts the vehicle at once);
- ``rate_peak``: the largest per-axis |body rate| (roll, pitch or yaw speed, deg/s);
- ``thrust_range``, ``thrust_std``: max - min and standard deviation of VFR_HUD.throttle (%; ArduCopter:
  its motors' throttle, ``motors->get_throttle() * 100``, an integer percent; hover at its learnt MOT_THST_HOVER,
  0.39 in SITL's parameters, ~37 % in flight);
- ``thrust_rate_peak``: the largest |change of throttle| (%/s), resampled and differenced as the flown
  acceleration is (:func:`gcs_tau.study.flown.central_rate`: over :data:`gcs_tau.study.flown.ACCEL_WINDOW` s,
  which also spreads the integer-percent steps);
- ``demand_std``, ``demand_rate_peak``: the same of ATTITUDE_TARGET.thrust x 100 (%; ArduCopter: the collective
  throttle demand before the tilt boost, ``attitude_control->get_throttle_in()``, not rounded), when logged.

A figure with no sample in its window is ``nan``; ``attitude_samples`` counts the ATTITUDE reports in the mission.
"""

from __future__ import annotations

import math

import numpy as np

from gcs_tau.flight.logfolder import Telemetry
from gcs_tau.study.flown import ACCEL_START_WINDOW, central_rate

ATTITUDE_FIGURES: tuple[str, ...] = ("roll_peak", "pitch_peak", "tilt_start", "rate_peak", "thrust_range", "thrust_std",
                                     "thrust_rate_peak", "demand_std", "demand_rate_peak")
"""The figures of :func:`attitude_figures` tabulated (deg, deg, deg, deg/s, %, %, %/s, %, %/s)."""
ATTITUDE_LABELS: dict[str, str] = {
    "roll_peak": "peak roll, absolute (deg)", "pitch_peak": "peak pitch, absolute (deg)",
    "tilt_start": f"peak tilt, first {ACCEL_START_WINDOW:g} s (deg)", "rate_peak": "peak body rate, per axis (deg/s)",
    "thrust_range": "throttle range, max - min (%)", "thrust_std": "throttle standard deviation (%)",
    "thrust_rate_peak": "peak throttle change (%/s)", "demand_std": "throttle demand standard deviation (%)",
    "demand_rate_peak": "peak throttle demand change (%/s)",
}  # fmt: skip


def attitude_figures(tel: Telemetry, t_end: float) -> dict[str, float]:
    """:data:`ATTITUDE_FIGURES` and ``attitude_samples`` of one vehicle-flight's ``tel`` (mission clock)
    over the mission ``[0, t_end]`` s (see the module docstring)."""
    nan = math.nan
    t = np.asarray(tel.t_att, float)
    sel = (t >= 0.0) & (t <= t_end)
    roll, pitch = np.asarray(tel.roll, float)[sel], np.asarray(tel.pitch, float)[sel]
    rates = np.asarray(tel.rates, float).reshape(-1, 3)
    rates = rates[sel] if len(rates) == len(t) else np.zeros((0, 3))
    tilt = np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0))[t[sel] <= ACCEL_START_WINDOW]
    thr, dthr = _series(tel.t_thr if tel.thrust_source == "VFR_HUD.throttle" else (), tel.thrust, t_end)
    dem, ddem = _series(tel.t_demand, tel.thrust_demand, t_end)

    def peak(a: np.ndarray, deg: bool = True) -> float:
        return float(np.degrees(np.abs(a).max()) if deg else np.abs(a).max()) if a.size else nan

    return {
        "roll_peak": peak(roll), "pitch_peak": peak(pitch), "tilt_start": peak(tilt), "rate_peak": peak(rates),
        "thrust_range": float(np.ptp(thr)) if thr.size else nan,
        "thrust_std": float(np.std(thr)) if thr.size else nan,
        "thrust_rate_peak": peak(dthr, deg=False),
        "demand_std": float(np.std(dem)) if dem.size else nan,
        "demand_rate_peak": peak(ddem, deg=False),
        "attitude_samples": float(sel.sum()),
    }


def _series(t: object, values: object, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """``(values in [0, t_end], their rates there)`` of a thrust series (:func:`gcs_tau.study.flown.central_rate`)."""
    ts = np.asarray(t, float)
    v = np.asarray(values, float)[: len(ts)]
    tr, dv = central_rate(ts, v[:, None])
    return v[(ts >= 0.0) & (ts <= t_end)], dv[(tr >= 0.0) & (tr <= t_end), 0]
