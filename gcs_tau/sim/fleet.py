"""Simulated fleets: spawn points, and ``SimFleet``, the engine in its own process.

``SimFleet`` starts ``python -m gcs_tau.sim.child`` (the same engine ``gcs-tau sim``
runs, in a separate process so that the GCS and the simulation do not share a GIL),
sends it the spawns and options as one JSON line on stdin and reads back one JSON line
with each vehicle's bound port. The child imports the very ``gcs_tau`` its parent runs
(:mod:`gcs_tau.core.childproc`), never one in the current folder. The child stops when its stdin closes, so it never
outlives the parent; ``__exit__`` closes stdin, waits, and terminates/kills if needed.
The child runs in its own session and ignores SIGINT: a Ctrl-C in the operator's terminal
interrupts the GCS, which aborts the flight, and the simulated vehicles must outlive it to
carry the abort out, as real vehicles would.
"""

from __future__ import annotations

import dataclasses
import json
import queue
import subprocess
import threading
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import Any

from gcs_tau.core import geo
from gcs_tau.core.childproc import child_environment, module_command
from gcs_tau.core.errors import InputError
from gcs_tau.core.fileio import check_name
from gcs_tau.sim.engine import SimConfig, SimVehicleInfo, VehicleSpawn

DEFAULT_ORIGIN = (47.397742, 8.545594, 488.0)
"""Where ``gcs-tau sim --vehicles N`` puts its fleet (PX4 SITL's default home)."""

MAX_FLEET = 250
"""Vehicles of one simulated fleet (each has its own MAVLink system id, 1-250)."""
START_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 10.0


def default_spawns(n: int, autopilot: str = "ardupilot", origin: tuple[float, float, float] = DEFAULT_ORIGIN,
                   spacing: float = 5.0) -> list[VehicleSpawn]:
    """``n`` vehicles on the ground in a row ``spacing`` m apart eastwards from ``origin``."""
    if n < 1 or n > MAX_FLEET:
        raise InputError(f"--vehicles must be 1-{MAX_FLEET}, got {n}")
    out = []
    for k in range(n):
        lat, lon, alt = geo.local_to_geodetic([k * spacing, 0.0, 0.0], origin, "enu")
        out.append(VehicleSpawn(f"uav{k + 1}", k + 1, float(lat), float(lon), float(alt), autopilot))
    return out


def spawns_for_plan(plan: Any, autopilot: str | Mapping[str, str] = "ardupilot") -> list[VehicleSpawn]:
    """One vehicle per plan trajectory, on the ground below its start (sysid 1, 2, ... in plan order).

    Needs ``plan.mission.origin`` (lat, lon, alt AMSL of the mission frame's origin, taken as
    ground level); the ground point below a start is (x, y, 0) in the mission frame. Each
    vehicle's home and EKF origin are its own spawn point, as on a real vehicle.
    """
    mission = plan.mission
    if mission.origin is None:
        raise InputError("mission.origin is required to spawn simulated vehicles (lat, lon, alt)")
    if not 1 <= len(plan.trajectories) <= MAX_FLEET:
        raise InputError(f"a simulated fleet has 1-{MAX_FLEET} vehicles (one system id each), the plan has {len(plan.trajectories)}")
    origin = (mission.origin.lat, mission.origin.lon, mission.origin.alt)
    frame = mission.frame
    spawns = []
    for k, (vid, traj) in enumerate(plan.trajectories.items()):
        check_name(vid, "vehicle id")  # it names the vehicle's record file
        start = [float(x) for x in traj.start]
        ground = [start[0], start[1], 0.0]
        lat, lon, alt = geo.local_to_geodetic(ground, origin, frame)
        ap = autopilot if isinstance(autopilot, str) else autopilot.get(vid, "ardupilot")
        if ap not in ("ardupilot", "px4"):
            raise InputError(f"autopilot for {vid}: expected ardupilot or px4, got {ap!r}")
        spawns.append(VehicleSpawn(str(vid), k + 1, float(lat), float(lon), float(alt), ap))
    return spawns


def _spawn_to_json(s: VehicleSpawn) -> dict:
    return dataclasses.asdict(s)


class SimFleet:
    """A simulated fleet running in a child process; use as a context manager.

    >>> with SimFleet(default_spawns(2), speedup=5) as fleet:   # doctest: +SKIP
    ...     url = fleet.vehicles[0].connection   # "udpout:127.0.0.1:PORT"
    """

    def __init__(self, spawns: Sequence[VehicleSpawn], *, speedup: float = 1.0, loss: float = 0.0,
                 latency_ms: float = 0.0, seed: int = 0, signing_key: str | None = None,
                 record_dir: str | None = None, **options: Any) -> None:
        self.spawns = list(spawns)
        self.config = SimConfig(speedup=float(speedup), loss=float(loss), latency_ms=float(latency_ms), seed=int(seed),
                                signing_key=signing_key, record_dir=None if record_dir is None else str(record_dir),
                                **options)
        self.vehicles: list[SimVehicleInfo] = []
        self._proc: subprocess.Popen[str] | None = None
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._lock = threading.Lock()

    @property
    def speedup(self) -> float:
        return self.config.speedup

    def __enter__(self) -> SimFleet:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def start(self) -> None:
        cfg = dataclasses.asdict(self.config)
        payload = json.dumps({"config": cfg, "spawns": [_spawn_to_json(s) for s in self.spawns]})
        # its own session: the operator's Ctrl-C (SIGINT to the terminal's foreground process group) reaches the
        # GCS, which then commands the abort to these vehicles; they must still be there to carry it out
        self._proc = subprocess.Popen(module_command("gcs_tau.sim.child"), stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, text=True, bufsize=1, start_new_session=True,
                                      env=child_environment())
        threading.Thread(target=self._read_stdout, daemon=True).start()
        try:
            assert self._proc.stdin is not None
            self._proc.stdin.write(payload + "\n")
            self._proc.stdin.flush()
            reply = self._reply(START_TIMEOUT_S)
            if "error" in reply:
                raise InputError(f"simulated fleet failed to start: {reply['error']}")
            self.vehicles = [SimVehicleInfo(**v) for v in reply["vehicles"]]
        except BaseException:
            self.close()
            raise

    def _read_stdout(self) -> None:
        proc = self._proc
        assert proc is not None and proc.stdout is not None
        for line in proc.stdout:
            self._lines.put(line)
        self._lines.put(None)

    def _reply(self, timeout: float) -> dict:
        try:
            line = self._lines.get(timeout=timeout)
        except queue.Empty:
            raise TimeoutError(f"simulated fleet did not answer within {timeout:.0f} s") from None
        if line is None:
            raise RuntimeError("simulated fleet process exited")
        return json.loads(line)

    def request(self, cmd: str, timeout: float = 10.0, **args: Any) -> dict:
        """Send a control request to the child (``stats``) and return its JSON answer."""
        with self._lock:
            proc = self._proc
            if proc is None or proc.stdin is None or proc.poll() is not None:
                raise RuntimeError("simulated fleet is not running")
            proc.stdin.write(json.dumps({"cmd": cmd, **args}) + "\n")
            proc.stdin.flush()
            return self._reply(timeout)

    def stats(self) -> dict:
        """Sim time, per-vehicle true state (NED from its EKF origin, lat/lon/alt), mode, counters."""
        return self.request("stats")

    def close(self) -> None:
        """Stop the child (it writes its record first) and reap it; idempotent."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        try:
            if proc.stdin is not None:
                proc.stdin.close()
        except OSError:
            pass
        try:
            proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.terminate()
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()
