"""Shared pieces of the ``test_fly_*`` fleet tests (not a test module).

Each test flies through the real CLI (``gcs_tau.cli.main``) or the Python API
(``gcs_tau.flight.simflight.fly_sim``) and asserts on the flight log. Two targets:

- ``sim``: the built-in simulated fleet, with ``--speedup`` ``FLY_SPEEDUP`` (environment
  ``GCS_TAU_FLY_SPEEDUP``, default 2) so that the suite stays fast and the ground station keeps up on a loaded machine;
- ``sitl``: real SITL vehicles named by the environment variable ``GCS_TAU_SITL``
  (``uav1=udpin:0.0.0.0:14550,uav2=udpin:0.0.0.0:14560,...``, one per vehicle of
  ``missions/paper-5uav.yaml``, each spawned on the ground below its plan start: see
  ``gcs-tau replay PLAN --dry-run`` for the starts). Without it those cases are skipped
  with that reason; fault-injection cases only run on the simulated fleet, and the signed
  flight needs ``GCS_TAU_SITL_SIGNING_KEY`` (the passphrase the SITL vehicles sign with).
"""

from __future__ import annotations

import atexit
import functools
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs_tau.core import geo
from gcs_tau.flight.log import read_csv_columns, read_events, read_summary

ROOT = Path(__file__).resolve().parent.parent
PAPER5 = ROOT / "missions" / "paper-5uav.yaml"
FLY_SPEEDUP = float(os.environ.get("GCS_TAU_FLY_SPEEDUP", "2"))
SITL_ENV = os.environ.get("GCS_TAU_SITL", "").strip()
NO_SITL = "GCS_TAU_SITL is not set: no real SITL vehicles to fly against (set it to ID=URL,ID=URL,...)"


def sitl_connections() -> list[str]:
    """``ID=URL`` items of ``GCS_TAU_SITL`` (comma or whitespace separated)."""
    return [x for x in SITL_ENV.replace(",", " ").split() if x]


def target_args(target: str) -> list[str]:
    """CLI arguments choosing the vehicles of ``target`` (``sim`` or ``sitl``)."""
    if target == "sim":
        return ["--sim", "--speedup", str(FLY_SPEEDUP)]
    if not SITL_ENV:
        pytest.skip(NO_SITL)
    args: list[str] = []
    for item in sitl_connections():
        args += ["--connect", item]
    return args


def as_terminal_job() -> None:
    """``preexec_fn`` of a ``gcs-tau`` process that a test interrupts as a terminal's Ctrl-C would:
    SIGINT back to its default. A shell starts background jobs (``pytest ... &``, ``nohup``) with
    SIGINT ignored, their children inherit that, and a Python started with SIGINT ignored never
    raises KeyboardInterrupt: the test would measure the shell, not gcs-tau."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@functools.cache
def _plan_dir() -> Path:
    """One temporary folder of the session's plans, removed when the test process exits."""
    folder = Path(tempfile.mkdtemp(prefix="gcs-tau-test-plans-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


@functools.cache
def _plan_file(mission: str) -> str:
    from gcs_tau.cli import main

    out = _plan_dir() / f"{Path(mission).stem}.json"
    assert main(["plan", mission, "-o", str(out)]) == 0
    return str(out)


def plan_copy(tmp_path: Path, mission: Path = PAPER5) -> Path:
    """A copy (in ``tmp_path``) of the plan of ``mission``, planned once per test session."""
    dst = tmp_path / f"{mission.stem}.json"
    shutil.copyfile(_plan_file(str(mission)), dst)
    return dst


def fly_cli(*args: str) -> int:
    from gcs_tau.cli import main

    return main(list(args))


def summary(log: Path) -> dict[str, Any]:
    return read_summary(log)


def event_names(log: Path) -> list[str]:
    return [e["event"] for e in read_events(log)]


def sim_track(log: Path, vehicle: str) -> dict[str, np.ndarray]:
    """The simulator's recorded true state of ``vehicle`` (from ``LOG/sim``): t (sim s),
    lat, lon, alt, armed, and mode names."""
    c = read_csv_columns(log / "sim" / f"{vehicle}.csv")
    out = {k: np.asarray([float(x) for x in c[k]]) for k in ("t", "lat", "lon", "alt", "armed")}
    out["mode"] = np.asarray(c["mode"])
    return out


def true_positions(log: Path, vehicle: str, origin: tuple[float, float, float], frame: str = "enu") -> np.ndarray:
    """The simulator's true positions of ``vehicle`` in the mission frame, (n, 3)."""
    s = sim_track(log, vehicle)
    return geo.geodetic_to_local(s["lat"], s["lon"], s["alt"], origin, frame)


def mavlogdump(tlog: Path, types: str) -> str:
    """``mavlogdump.py --types TYPES TLOG``'s output, run at nice +10: a CPU-bound check, which must not
    take the CPU from a flight the other pytest-xdist worker flies meanwhile."""
    tool = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run([sys.executable, str(tool), "--types", types, str(tlog)], capture_output=True, text=True, timeout=120,
                         preexec_fn=lambda: os.nice(10))
    assert out.returncode == 0, out.stderr
    return out.stdout


def assert_log_complete(log: Path, vehicles: list[str]) -> None:
    """Every file of the log folder is there and readable."""
    s = summary(log)
    assert s["format"] == "gcs-tau-flight" and s["status"] != "running"
    assert (log / "plan.json").exists()
    names = event_names(log)
    assert names[0] == "start" and names[-1] == "log closed"
    for v in vehicles:
        assert (log / f"{v}.tlog").stat().st_size > 0
        assert "HEARTBEAT" in mavlogdump(log / f"{v}.tlog", "HEARTBEAT")
        assert (log / "track" / f"{v}.csv").exists() and (log / "setpoints" / f"{v}.csv").exists()


def assert_refused_by_the_link_budget(log: Path, code: int, capacity: str, available: str) -> None:
    """The paper fleet's flight (log ``log``, exit ``code``) was refused by the link budget before anything
    connected or armed, naming its need and ``80% of its {capacity} B/s is {available} B/s``."""
    s = summary(log)
    assert code == 1 and s["status"] == "refused"
    reason = s["reason"]
    assert reason.startswith("link budget: ") and "(uav1, uav2, uav3, uav4, uav5) needs " in reason
    assert f"80% of its {capacity} B/s is {available} B/s" in reason
    names = event_names(log)
    assert "link budget" in names and "link opened" not in names and "armed" not in names
    for vid in ("uav1", "uav2", "uav3", "uav4", "uav5"):
        assert not sim_track(log, vid)["armed"].any(), vid

