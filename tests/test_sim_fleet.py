"""SimFleet (the engine in its own process), spawns for a plan, and the sim/export commands."""

from __future__ import annotations

import csv
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gcs_tau.cli import main as cli_main
from gcs_tau.core import geo
from gcs_tau.core.missionfile import load_mission
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.planning.planfile import Plan, load_plan, save_plan
from gcs_tau.sim import SimFleet, VehicleSpawn, default_spawns, spawns_for_plan

ROOT = Path(__file__).resolve().parents[1]


def _plan(origin: bool = True) -> Plan:
    mission = load_mission(ROOT / "missions" / "paper-5uav.yaml")
    if not origin:
        import dataclasses

        mission = dataclasses.replace(mission, origin=None)
    trajs = {v.id: Trajectory((Segment.straight("tau-h", 0.0, mission.arrival_time, v.start, v.goal, 0.4),))
             for v in mission.vehicles}
    return Plan(mission, "tau-h", 1, True, "global", trajs, {})


def test_spawns_for_plan_put_each_vehicle_on_the_ground_below_its_start():
    plan = _plan()
    spawns = spawns_for_plan(plan, {"uav2": "px4"})
    assert [s.sysid for s in spawns] == [1, 2, 3, 4, 5]
    assert [s.autopilot for s in spawns] == ["ardupilot", "px4", "ardupilot", "ardupilot", "ardupilot"]
    o = plan.mission.origin
    for s, v in zip(spawns, plan.mission.vehicles):
        local = geo.geodetic_to_local(s.lat, s.lon, s.alt, (o.lat, o.lon, o.alt), "enu")
        np.testing.assert_allclose(local, [v.start[0], v.start[1], 0.0], atol=1e-6)
    from gcs_tau.core.errors import InputError

    with pytest.raises(InputError, match="origin"):
        spawns_for_plan(_plan(origin=False))


def test_fleet_process_serves_mavlink_and_is_reaped_on_exit():
    spawns = [VehicleSpawn("a", 1, 47.397742, 8.545594, 488.0), VehicleSpawn("b", 2, 47.3978, 8.5456, 488.0, "px4")]
    with SimFleet(spawns, speedup=5.0, seed=3) as fleet:
        proc = fleet._proc
        assert [v.connection.startswith("udpout:127.0.0.1:") for v in fleet.vehicles] == [True, True]
        assert fleet.vehicles[1].mavsdk_url.startswith("udpout://127.0.0.1:") and fleet.speedup == 5.0
        conns = [mavutil.mavlink_connection(v.connection, source_system=255) for v in fleet.vehicles]
        try:
            for c in conns:
                c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hbs = [c.wait_heartbeat(timeout=10) for c in conns]
            assert [h.get_srcSystem() for h in hbs] == [1, 2]
            assert [h.autopilot for h in hbs] == [mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_AUTOPILOT_PX4]
            stats = fleet.stats()
            assert [v["name"] for v in stats["vehicles"]] == ["a", "b"] and stats["t"] > 0
            assert stats["vehicles"][0]["peers"] == 1
        finally:
            for c in conns:
                c.close()
    assert proc.poll() is not None


def test_fleet_closes_on_exception_and_writes_its_record(tmp_path):
    rec = tmp_path / "rec"
    with pytest.raises(RuntimeError, match="boom"):
        with SimFleet(default_spawns(2), speedup=10.0, record_dir=rec) as fleet:
            proc = fleet._proc
            deadline = time.monotonic() + 10
            while fleet.stats()["t"] < 1.0 and time.monotonic() < deadline:
                time.sleep(0.05)
            raise RuntimeError("boom")
    assert proc.poll() is not None
    rows = list(csv.DictReader(open(rec / "uav1.csv")))
    assert len(rows) >= 40 and float(rows[-1]["t"]) >= 1.0
    assert float(rows[0]["lat"]) == pytest.approx(47.397742, abs=1e-7)
    assert rows[0]["mode"] == "STABILIZE" and rows[0]["armed"] == "0"


def test_fleet_reports_bad_spawns():
    with pytest.raises(ValueError, match="autopilot"):
        VehicleSpawn("x", 1, 0.0, 0.0, 0.0, "inav")
    from gcs_tau.core.errors import InputError

    with pytest.raises(InputError, match="failed to start"):
        with SimFleet([VehicleSpawn("x", 1, 0, 0, 0), VehicleSpawn("x", 2, 0, 0, 0)]):
            pass


def test_export_writes_one_csv_per_vehicle(tmp_path, capsys):
    plan = _plan()
    path = tmp_path / "plan.json"
    save_plan(plan, path)
    out = tmp_path / "csv"
    assert cli_main(["export", str(path), "--rate", "10", "-o", str(out)]) == 0
    loaded = load_plan(path)
    files = sorted(p.name for p in out.iterdir())
    assert files == [f"{vid}.csv" for vid in sorted(loaded.trajectories)]
    rows = list(csv.DictReader(open(out / "uav1.csv")))
    assert list(rows[0]) == ["t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "lat", "lon", "alt"]
    assert len(rows) == 401 and float(rows[-1]["t"]) == pytest.approx(40.0)
    goal = plan.mission.vehicles[0].goal
    np.testing.assert_allclose([float(rows[-1][k]) for k in "xyz"], goal, atol=1e-3)
    assert float(rows[-1]["alt"]) == pytest.approx(488.0 + goal[2], abs=1e-2)
    assert cli_main(["export", str(path), "--rate", "100", "-o", str(out)]) == 2
    assert "1-50 Hz" in capsys.readouterr().err
    save_plan(_plan(origin=False), path)
    assert cli_main(["export", str(path), "-o", str(tmp_path / "n")]) == 0
    assert "lat" not in open(tmp_path / "n" / "uav1.csv").readline()


def test_sim_command_prints_connection_lines_and_stops():
    proc = subprocess.run([sys.executable, "-m", "gcs_tau", "sim", "--vehicles", "3", "--autopilot", "px4",
                           "--duration", "1", "--speedup", "5"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 3
    name, sysid, ap, conn, url = lines[1].split()
    assert (name, sysid, ap) == ("uav2", "sysid=2", "px4")
    assert conn.startswith("udpout:127.0.0.1:") and url.startswith("udpout://127.0.0.1:")
    bad = subprocess.run([sys.executable, "-m", "gcs_tau", "sim", "--vehicles", "2", "--refuse-arm", "nobody"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "nobody" in bad.stderr and "Traceback" not in bad.stderr


def test_sim_command_with_a_plan_spawns_below_the_starts(tmp_path):
    path = tmp_path / "plan.json"
    save_plan(_plan(), path)
    rec = tmp_path / "rec"
    proc = subprocess.run([sys.executable, "-m", "gcs_tau", "sim", "--plan", str(path), "--autopilot", "uav3=px4",
                           "--duration", "0.5", "--speedup", "5", "--record", str(rec)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = [ln.split() for ln in proc.stdout.strip().splitlines()]
    assert [ln[0] for ln in lines] == ["uav1", "uav2", "uav3", "uav4", "uav5"]
    assert [ln[2] for ln in lines] == ["ardupilot", "ardupilot", "px4", "ardupilot", "ardupilot"]
    row = next(csv.DictReader(open(rec / "uav2.csv")))
    o = _plan().mission.origin
    local = geo.geodetic_to_local(float(row["lat"]), float(row["lon"]), float(row["alt"]), (o.lat, o.lon, o.alt), "enu")
    np.testing.assert_allclose(local, [27.0, 3.0, 0.0], atol=1e-3)
