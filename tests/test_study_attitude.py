"""Attitude and thrust in the study's flights: the streams a flight asks for, what a simulated flight logs,
and the per vehicle-flight figures tabulated like the tracking ones."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gcs_tau.core.errors import InputError
from gcs_tau.flight.logfolder import Telemetry
from gcs_tau.flight.options import FlyOptions
from gcs_tau.flight.streamrates import ATTITUDE_STREAMS, TelemetryPlan
from gcs_tau.study.attitude import ATTITUDE_FIGURES, ATTITUDE_LABELS, attitude_figures
from gcs_tau.study.flown import paired_table, table_markdown

ARRIVAL = 6.0
SPEEDUP = 5.0
"""The simulated flight's speedup; its abort limit is 2 m and its link timeout 8 s (a loaded machine's stalls are
not what is tested), and it counts at least half the reports asked for (the 1 Hz default would give 6)."""


def _telemetry(t: np.ndarray, roll: np.ndarray, roll_rate: np.ndarray, throttle: np.ndarray, demand: np.ndarray) -> Telemetry:
    z = np.zeros_like(t)
    return Telemetry(t, roll, z, t, throttle, "VFR_HUD.throttle", z, np.stack([roll_rate, z, z], axis=-1), t, demand)


def test_a_flight_asks_for_attitude_and_thrust_only_when_it_studies_them() -> None:
    plain = TelemetryPlan(10.0)
    assert not set(ATTITUDE_STREAMS) - {"ATTITUDE"} & set(plain.flight) and plain.flight["ATTITUDE"] == 1.0
    study = TelemetryPlan(10.0, attitude_hz=10.0)
    assert {n: study.flight[n] for n in ATTITUDE_STREAMS} == dict.fromkeys(ATTITUDE_STREAMS, 10.0)
    assert set(ATTITUDE_STREAMS) <= set(study.changed())  # asked for at arming, not before
    assert set(study.checks) == set(plain.checks)
    slow = study.scaled(0.5)  # a slow shared link: scaled like the rest, the thrust not quieted
    assert slow.flight["VFR_HUD"] == 5.0 and "VFR_HUD" not in slow.quiet and slow.nominal() == study
    with pytest.raises(InputError, match="--attitude-rate"):
        FlyOptions(attitude_rate=-1.0)


def test_attitude_figures_take_the_mission_window_in_degrees_and_percent() -> None:
    t = np.round(np.arange(-2.0, 8.0, 0.1), 6)
    mission = (t >= 0) & (t <= ARRIVAL)
    roll = np.radians(np.where(mission, 10.0 * np.sin(np.pi * t / ARRIVAL), 30.0))  # 30 deg outside
    roll_rate = np.radians(np.where(mission, 10.0 * np.pi / ARRIVAL * np.cos(np.pi * t / ARRIVAL), 90.0))
    throttle = np.where(t < 3.0, 39.0, 41.0)  # one 2 % step at 3 s
    demand = 39.0 + 0.5 * t  # 0.5 %/s
    f = attitude_figures(_telemetry(t, roll, roll_rate, throttle, demand), ARRIVAL)
    assert f["roll_peak"] == pytest.approx(10.0, abs=0.05) and f["pitch_peak"] == 0.0
    assert f["tilt_start"] == pytest.approx(10.0 * math.sin(np.pi * 0.5 / ARRIVAL), abs=0.05)
    assert f["rate_peak"] == pytest.approx(10.0 * np.pi / ARRIVAL)
    assert f["thrust_range"] == 2.0 and f["thrust_rate_peak"] == pytest.approx(2.0 / 0.4)  # the step over the 0.4 s window
    assert f["demand_rate_peak"] == pytest.approx(0.5) and f["attitude_samples"] == 61
    none = attitude_figures(_telemetry(t[:0], roll[:0], roll_rate[:0], throttle[:0], demand[:0]), ARRIVAL)
    assert all(math.isnan(none[k]) for k in ATTITUDE_FIGURES) and none["attitude_samples"] == 0


def test_attitude_figures_are_paired_by_case_like_the_tracking_ones() -> None:
    recs = [{"case": c, "vehicle": v, "method": m, "roll_peak": base + (3.0 if m == "tau-g" else 0.0)}
            for c, base in enumerate((4.0, 5.0, 7.0)) for v in "ab" for m in ("tau-g", "tau-h")]
    tab = paired_table(recs, ("tau-g", "tau-h"), ("roll_peak",))
    assert tab.pairs["roll_peak"][0].diff.value == pytest.approx(3.0) and tab.pairs["roll_peak"][0].test.pairs == 3
    assert "| peak roll, absolute (deg) | 8.33 [" in table_markdown(tab, 2, ATTITUDE_LABELS)


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-vehicle simulated ArduPilot flight at :data:`SPEEDUP` logging attitude and thrust at 10 Hz, in the
    study's folder layout (``OUT/sim/c000-tau-h``, :func:`gcs_tau.study.flyrun.flight_folder`)."""
    from gcs_tau.core.missionfile import mission_from_dict
    from gcs_tau.flight.simflight import fly_sim
    from gcs_tau.planning import planfile
    from gcs_tau.planning.planner import plan_mission

    out = tmp_path_factory.mktemp("att")
    mission = mission_from_dict({
        "name": "att", "arrival_time": ARRIVAL, "limits": {"vmax": 5.0, "amax": 2.0}, "paz": {"diameter": 3.0, "height": 3.0},
        "safe_distance": 1.0, "origin": {"lat": 47.397742, "lon": 8.545594, "alt": 488.0},
        "vehicles": [{"id": "a", "start": [0.0, 0.0, 3.0], "goal": [8.0, 6.0, 3.0]}]})
    plan = plan_mission(mission)
    folder = out / "sim" / "c000-tau-h"
    opts = FlyOptions(speedup=SPEEDUP, link_timeout=8.0, max_tracking_error=2.0, attitude_rate=10.0)
    res = fly_sim(plan, opts, folder / "log",
                  plan_text=planfile.plan_text(plan))
    assert res.status == "completed", res.reason
    (folder / "done.json").write_text(json.dumps({"status": "completed", "log": "log"}))
    return out


def test_a_study_flight_logs_attitude_and_thrust_at_its_rate(flown: Path) -> None:
    from gcs_tau.flight.logfolder import load_flight

    data = load_flight(flown / "sim" / "c000-tau-h" / "log")
    tel = data.telemetry["a"]
    mission = (tel.t_att >= 0.0) & (tel.t_att <= ARRIVAL)
    assert 0.5 * 10.0 * ARRIVAL <= mission.sum() <= 1.2 * 10.0 * ARRIVAL + 1  # 10 Hz of vehicle time
    assert tel.thrust_source == "VFR_HUD.throttle" and tel.rates.shape == (len(tel.t_att), 3)
    hover = tel.thrust[(tel.t_thr >= 0.0) & (tel.t_thr <= ARRIVAL)]
    assert hover.min() >= 30.0 and hover.max() <= 50.0  # ArduCopter hovers at MOT_THST_HOVER 39 %
    demand = tel.thrust_demand[(tel.t_demand >= 0.0) & (tel.t_demand <= ARRIVAL)]
    assert demand.size and demand.min() >= 30.0 and demand.max() <= 50.0


def test_the_study_records_carry_the_attitude_figures(flown: Path) -> None:
    from gcs_tau.study.flyrun import flight_records

    (rec,) = flight_records(flown, "sim", [0], ["tau-h"])
    assert rec["attitude_samples"] >= 30 and 0.0 < rec["roll_peak"] < 35.0 and 0.0 < rec["pitch_peak"] < 35.0
    assert all(math.isfinite(rec[k]) for k in ATTITUDE_FIGURES)


def test_the_flyability_summary_tabulates_attitude_and_thrust(flown: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gcs_tau import cli

    assert cli.main(["bench", "flyability", "--fleet", "sim", "--cases", "1", "--methods", "tau-h", "--report-only",
                     "-o", str(flown)]) == 0
    page = (flown / "sim-summary.md").read_text()
    assert "Attitude and thrust (ATTITUDE, VFR_HUD and ATTITUDE_TARGET at 10 Hz" in page and "| peak roll, absolute (deg) |" in page
    assert "roll_peak" in (flown / "sim-records.csv").read_text().splitlines()[0]
    capsys.readouterr()
