"""``gcs-tau export``: one setpoint CSV per vehicle, mission frame and (with an origin) lat/lon/alt."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from planhelp import straight_plan

from gcs_tau.cli import main as cli_main
from gcs_tau.planning.planfile import load_plan, save_plan


def _rows(path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def test_export_writes_one_csv_per_vehicle(tmp_path, capsys):
    plan = straight_plan()
    path = tmp_path / "plan.json"
    save_plan(plan, path)
    out = tmp_path / "csv"
    assert cli_main(["export", str(path), "--rate", "10", "-o", str(out)]) == 0
    loaded = load_plan(path)
    files = sorted(p.name for p in out.iterdir())
    assert files == [f"{vid}.csv" for vid in sorted(loaded.trajectories)]
    rows = _rows(out / "uav1.csv")
    assert list(rows[0]) == ["t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "lat", "lon", "alt"]
    assert len(rows) == 401 and float(rows[-1]["t"]) == pytest.approx(40.0)
    goal = plan.mission.vehicles[0].goal
    np.testing.assert_allclose([float(rows[-1][k]) for k in "xyz"], goal, atol=1e-3)
    assert float(rows[-1]["alt"]) == pytest.approx(488.0 + goal[2], abs=1e-2)
    assert cli_main(["export", str(path), "--rate", "100", "-o", str(out)]) == 2
    assert "1-50 Hz" in capsys.readouterr().err
    save_plan(straight_plan(origin=False), path)
    assert cli_main(["export", str(path), "-o", str(tmp_path / "n")]) == 0
    assert "lat" not in list(_rows(tmp_path / "n" / "uav1.csv")[0])
