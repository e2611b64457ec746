"""SimFleet (the engine in its own process), spawns for a plan, and the ``sim`` command."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from planhelp import straight_plan

from gcs_tau.core import geo
from gcs_tau.core.errors import InputError
from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.planning.planfile import save_plan
from gcs_tau.sim import SimFleet, VehicleSpawn, default_spawns, spawns_for_plan


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def test_spawns_for_plan_put_each_vehicle_on_the_ground_below_its_start():
    plan = straight_plan()
    spawns = spawns_for_plan(plan, {"uav2": "px4"})
    assert [s.sysid for s in spawns] == [1, 2, 3, 4, 5]
    assert [s.autopilot for s in spawns] == ["ardupilot", "px4", "ardupilot", "ardupilot", "ardupilot"]
    o = plan.mission.origin
    for s, v in zip(spawns, plan.mission.vehicles, strict=True):
        local = geo.geodetic_to_local(s.lat, s.lon, s.alt, (o.lat, o.lon, o.alt), "enu")
        np.testing.assert_allclose(local, [v.start[0], v.start[1], 0.0], atol=1e-6)
    with pytest.raises(InputError, match="origin"):
        spawns_for_plan(straight_plan(origin=False))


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


def test_fleet_process_runs_this_gcs_tau_whatever_the_current_folder(tmp_path, monkeypatch):
    """Started from inside another checkout (a ``gcs_tau/`` folder in the current directory), the fleet still runs
    the simulator of the gcs-tau that started it."""
    other = tmp_path / "gcs_tau" / "sim"
    other.mkdir(parents=True)
    (tmp_path / "gcs_tau" / "__init__.py").write_text("raise ImportError('the other checkout was imported')\n")
    (other / "__init__.py").write_text("")
    monkeypatch.chdir(tmp_path)
    with SimFleet([VehicleSpawn("a", 1, 47.397742, 8.545594, 488.0)], speedup=5.0, seed=3) as fleet:
        assert fleet.vehicles[0].connection.startswith("udpout:127.0.0.1:")


def test_fleet_closes_on_exception_and_writes_its_record(tmp_path):
    rec = tmp_path / "rec"
    with pytest.raises(RuntimeError, match="boom"), SimFleet(default_spawns(2), speedup=10.0, record_dir=rec) as fleet:
        proc = fleet._proc
        deadline = time.monotonic() + 10
        while fleet.stats()["t"] < 1.0 and time.monotonic() < deadline:
            time.sleep(0.05)
        raise RuntimeError("boom")
    assert proc.poll() is not None
    rows = _rows(rec / "uav1.csv")
    assert len(rows) >= 40 and float(rows[-1]["t"]) >= 1.0
    assert float(rows[0]["lat"]) == pytest.approx(47.397742, abs=1e-7)
    assert rows[0]["mode"] == "STABILIZE" and rows[0]["armed"] == "0"
    # and how its clock kept up with the wall clock (what tells a starved simulator)
    clock = json.loads((rec / "clock.json").read_text())
    assert clock["t"] >= 1.0 and clock["steps"] >= 100 and clock["speedup"] == 10.0
    assert clock["overruns"] >= 0 and clock["longest_late"] >= 0.0 and clock["wall"] > 0
    # and what each vehicle's link carried (what tells a lost command from one the vehicle refused)
    links = json.loads((rec / "links.json").read_text())
    assert set(links) == {"uav1", "uav2"} and links["uav1"]["commands"] == [] and links["uav1"]["link"]["handler_errors"] == 0


def test_fleet_reports_bad_spawns():
    with pytest.raises(ValueError, match="autopilot"):
        VehicleSpawn("x", 1, 0.0, 0.0, 0.0, "inav")
    with pytest.raises(InputError, match="failed to start"), SimFleet([VehicleSpawn("x", 1, 0, 0, 0), VehicleSpawn("x", 2, 0, 0, 0)]):
        pass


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
    save_plan(straight_plan(), path)
    rec = tmp_path / "rec"
    proc = subprocess.run([sys.executable, "-m", "gcs_tau", "sim", "--plan", str(path), "--autopilot", "uav3=px4",
                           "--duration", "0.5", "--speedup", "5", "--record", str(rec)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = [ln.split() for ln in proc.stdout.strip().splitlines()]
    assert [ln[0] for ln in lines] == ["uav1", "uav2", "uav3", "uav4", "uav5"]
    assert [ln[2] for ln in lines] == ["ardupilot", "ardupilot", "px4", "ardupilot", "ardupilot"]
    row = _rows(rec / "uav2.csv")[0]
    o = straight_plan().mission.origin
    local = geo.geodetic_to_local(float(row["lat"]), float(row["lon"]), float(row["alt"]), (o.lat, o.lon, o.alt), "enu")
    np.testing.assert_allclose(local, [27.0, 3.0, 0.0], atol=1e-3)
