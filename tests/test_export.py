"""``gcs-tau export``: one setpoint CSV per vehicle, mission frame and (with an origin) lat/lon/alt."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from planhelp import parallel_plan, straight_plan

from gcs_tau.cli import main as cli_main
from gcs_tau.commands.export import export_plan
from gcs_tau.core.errors import InputError
from gcs_tau.planning.planfile import load_plan, save_plan


def _rows(path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def test_export_writes_one_csv_per_vehicle(tmp_path, capsys):
    plan = parallel_plan()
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
    with pytest.raises(SystemExit):
        cli_main(["export", str(path), "--rate", "100", "-o", str(out)])
    assert "--rate: expected a finite number >= 1 and <= 50" in capsys.readouterr().err
    save_plan(parallel_plan(origin=False), path)
    assert cli_main(["export", str(path), "-o", str(tmp_path / "n")]) == 0
    assert "lat" not in list(_rows(tmp_path / "n" / "uav1.csv")[0])


def test_export_refuses_a_plan_that_does_not_verify_or_was_edited(tmp_path, capsys):
    path = tmp_path / "plan.json"
    save_plan(straight_plan(), path)  # straight through each other, via points skipped
    assert cli_main(["export", str(path), "-o", str(tmp_path / "a")]) == 1
    assert "refused" in capsys.readouterr().err and not (tmp_path / "a").exists()
    save_plan(parallel_plan(), path)
    data = json.loads(path.read_text())
    data["vehicles"][0]["id"] = "../../../pwned"  # an id that would write outside -o
    path.write_text(json.dumps(data))
    assert cli_main(["export", str(path), "-o", str(tmp_path / "out" / "csv")]) == 1
    assert "edited after planning" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["plan.json"]


def test_export_checks_the_output_folder_and_yaw_first(tmp_path, capsys):
    path = tmp_path / "plan.json"
    save_plan(parallel_plan(), path)
    (tmp_path / "afile").write_text("x")
    for out, why in ((tmp_path / "afile", "is a file, not a folder"), (tmp_path / "afile" / "sub", "is a file, not a folder"),
                     ("", "an empty path"), (tmp_path / ("n" * 300), "longer than")):
        assert cli_main(["export", str(path), "-o", str(out)]) == 2
        assert why in capsys.readouterr().err
    for yaw in ("nan", "inf", "-inf", "north"):
        assert cli_main(["export", str(path), "-o", str(tmp_path / "y"), f"--yaw={yaw}"]) == 2
        assert "--yaw: expected a heading in degrees or 'track'" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()


def test_export_writes_ids_only_as_plain_names(tmp_path):
    with pytest.raises(InputError, match="cannot be used as a file name"):
        export_plan(parallel_plan(ids=("uav1", "..")), 10.0, tmp_path / "out")
    assert not (tmp_path / "out").exists()
