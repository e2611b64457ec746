"""Tracking when flown (pure part): figures of a vehicle-flight and the paired table of given records."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.study.flown import flown_acceleration, flown_figures, paired_table, table_markdown, usable


def _records() -> list[dict[str, object]]:
    """3 cases x 2 vehicles x 2 methods: tau-g tracks 0.10 m worse on every vehicle of every case."""
    out: list[dict[str, object]] = []
    for case, base in enumerate((0.1, 0.2, 0.4)):
        for v, extra in (("a", 0.0), ("b", 0.02)):
            out.append({"case": case, "vehicle": v, "method": "tau-h", "status": "completed", "rms": base + extra, "track_gap": 0.1})
            out.append({"case": case, "vehicle": v, "method": "tau-g", "status": "completed", "rms": base + extra + 0.1, "track_gap": 0.1})
    return out


def test_paired_table_averages_a_case_over_its_vehicles_and_pairs_methods_by_case() -> None:
    tab = paired_table(_records(), ("tau-g", "tau-h"), ("rms",))
    h = tab.means["rms"]["tau-h"]
    assert h.n == 3 and h.value == pytest.approx(np.mean([0.11, 0.21, 0.41]))
    assert h.low <= h.value <= h.high
    (row,) = tab.pairs["rms"]
    assert (row.a, row.b) == ("tau-g", "tau-h")
    assert row.diff.value == pytest.approx(0.1) and row.test.pairs == 3
    assert row.test.median_diff == pytest.approx(0.1)
    assert row.test.p == pytest.approx(0.25)  # exact two-sided Wilcoxon, 3 pairs all one way: 2 / 2^3
    assert tab.vehicle_flights == {"tau-g": 6, "tau-h": 6} and tab.cases == {"tau-g": 3, "tau-h": 3}
    md = table_markdown(tab)
    assert "| RMS tracking error (m) | 0.343 [" in md and "p=0.25 (3)" in md


def test_a_case_one_method_missed_is_left_out_of_the_pairs_not_of_the_means() -> None:
    recs = [r for r in _records() if not (r["case"] == 2 and r["method"] == "tau-g")]
    tab = paired_table(recs, ("tau-g", "tau-h"), ("rms",))
    assert tab.means["rms"]["tau-h"].n == 3 and tab.means["rms"]["tau-g"].n == 2
    assert tab.pairs["rms"][0].test.pairs == 2


def test_starved_and_unfinished_flights_are_not_tabulated() -> None:
    recs = _records()
    recs[0] = {**recs[0], "track_gap": 3.5}  # case 0, tau-h, vehicle a: reports 3.5 s apart
    recs[5] = {**recs[5], "gap_max_ms": 3159.0}  # case 1, tau-g: the ground station sent nothing for 3.2 s
    recs.append({"case": 3, "vehicle": "a", "method": "tau-g", "status": "aborted"})
    kept, starved = usable(recs)
    assert starved == [(0, "tau-h"), (1, "tau-g")]
    assert not any((r["case"], r["method"]) in starved for r in kept)
    assert all(r["status"] == "completed" for r in kept) and len(kept) == len(recs) - 5


def test_flown_figures_of_a_vehicle_on_its_plan_and_a_constant_acceleration() -> None:
    leg = Trajectory((Segment.straight("tau-h", 0.0, 5.0, [0.0, 0.0, 0.0], [10.0, 0.0, 0.0], 0.8),))
    t = np.arange(-1.0, 6.0, 0.1)
    pos, vel = leg.state(np.clip(t, 0.0, 5.0))[:2]
    f = flown_figures(t, pos + np.array([0.0, 0.3, 0.0]), vel, leg, 5.0)  # flown 0.3 m beside the plan
    assert f["rms"] == pytest.approx(0.3) and f["max"] == pytest.approx(0.3) and f["rms_start"] == pytest.approx(0.3)
    assert f["plan_accel_start"] == pytest.approx(0.0, abs=1e-12) and f["track_gap"] == pytest.approx(0.1)
    ta, acc = flown_acceleration(t, np.stack([1.5 * t, 0 * t, 0 * t], axis=-1))
    assert np.allclose(acc[:, 0], 1.5) and len(ta) == len(acc)
    assert math.isnan(flown_figures(t[:0], pos[:0], vel[:0], leg, 5.0)["rms"])


def test_ring_case_missions_put_the_slots_apart_and_differ_only_in_the_method(tmp_path: Path) -> None:
    from gcs_tau.core.missionfile import load_mission
    from gcs_tau.sitl.ring import AC_TOLERANCE, CENTRE, ORIGIN, START_ALT, ring_point
    from gcs_tau.study.flycases import ring_case, ring_case_mission

    case = ring_case(3, seed=1)
    assert case == ring_case(3, seed=1) and case != ring_case(4, seed=1)
    grounds = [ring_point(a) for a in (0.0, 120.0, 240.0)]
    missions = {}
    for m in ("tau-g", "tau-h-pass"):
        path = tmp_path / f"{m}.yaml"
        path.write_text(ring_case_mission("x", ["ac1", "ac2", "ac3"], grounds, case, m, origin=ORIGIN, centre=CENTRE,
                                          start_alt=START_ALT, tolerance=AC_TOLERANCE))
        missions[m] = load_mission(path)
    g, p = missions["tau-g"], missions["tau-h-pass"]
    assert (g.planner.strategy, g.via_mode, p.planner.strategy, p.via_mode) == ("tau-g", "stop", "tau-h", "pass")
    assert g.arrival_time == p.arrival_time and [v.via for v in g.vehicles] == [v.via for v in p.vehicles]
    slots = np.array([v.via[0] for v in g.vehicles])
    gaps = np.linalg.norm(slots[:, None] - slots[None], axis=-1)[np.triu_indices(3, 1)]
    assert np.allclose(gaps, case.offset * math.sqrt(3.0), atol=2e-3)
    assert all(np.allclose(v.goal[:2], 2 * CENTRE - np.asarray(v.start[:2]), atol=1e-3) for v in g.vehicles)


def test_bench_flyability_names_a_folder_without_flights(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gcs_tau import cli

    assert cli.main(["bench", "flyability", "--fleet", "real", "--report-only", "-o", str(tmp_path)]) == 2
    assert "no flights of --fleet real" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "flyability", "--fleet", "px4", "-o", str(tmp_path)])
    assert exc.value.code == 2
