"""``StackFleet.hold`` / ``let_go``: ArduCopter SITL runs only while a client is connected to its
MAVLink port (one client at a time), so the fleet keeps one connected between ground stations
and leaves the port when one is to connect. Checked against a TCP server that behaves as that
port does (serves one client at a time), standing in for the stack's process."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from gcs_tau.sitl.stacks import RealStack, StackFleet, StackSpawn


class OneClientPort:
    """A loopback TCP port serving one client at a time, recording each client's connect and close."""

    def __init__(self) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.server.settimeout(0.2)
        self.port = self.server.getsockname()[1]
        self.events: list[str] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.serve, daemon=True)
        self.thread.start()

    def serve(self) -> None:
        n = 0
        while not self.stop.is_set():
            try:
                conn, _ = self.server.accept()
            except TimeoutError:
                continue
            n += 1
            self.events.append(f"connect {n}")
            conn.settimeout(0.2)
            with conn:
                conn.sendall(b"\xfd" * 12)  # a first packet, as the stack's HEARTBEAT (the holder reads it)
                while not self.stop.is_set():
                    try:
                        if not conn.recv(64):
                            break
                    except TimeoutError:
                        continue
                    except OSError:  # reset by a client that left with data unread
                        break
            self.events.append(f"close {n}")

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.server.close()


def wait_for(pred, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def test_a_held_arducopter_port_is_left_to_the_ground_station_on_let_go(tmp_path: Path) -> None:
    port = OneClientPort()
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    st = RealStack(StackSpawn("ac1", "arducopter", 0.0, 0.0), 10, 11, tmp_path, proc, f"tcp:127.0.0.1:{port.port}",
                   {"mavlink": port.port}, time.monotonic(), tmp_path / "out.txt")
    fleet = StackFleet(tmp_path, tmp=tmp_path)
    try:
        fleet.hold(st)
        assert fleet.held(st) and wait_for(lambda: port.events == ["connect 1"])
        # a ground station connecting now waits: the port serves the holder
        gcs = socket.create_connection(("127.0.0.1", port.port), timeout=2.0)
        time.sleep(0.5)
        assert port.events == ["connect 1"]
        fleet.let_go([st])
        assert not fleet.held(st)
        assert wait_for(lambda: port.events == ["connect 1", "close 1", "connect 2"])  # the ground station's turn
        gcs.close()
        fleet.hold(st)  # held again after the flight
        assert wait_for(lambda: port.events[-1] == "connect 3")
    finally:
        fleet.let_go()
        proc.kill()
        proc.wait(5)
        port.close()
    assert port.events[-1] == "close 3"


FAKE_ARDUCOPTER = """#!{python}
# start-arducopter INSTANCE SYSID HOME WORKDIR, standing in for the launcher: serves its MAVLink TCP port
import socket, sys, time
server = socket.create_server(("127.0.0.1", 5760 + 10 * int(sys.argv[1])))
while True:
    conn, _ = server.accept()
    conn.sendall(b"\\xfd" * 12)
"""


def test_a_stack_restarted_from_a_short_lived_thread_keeps_running(tmp_path: Path) -> None:
    # RealFleet.settle power-cycles vehicles from one thread each; the stack's PR_SET_PDEATHSIG follows
    # the thread that started it, so a restart must not die with that thread
    folder = tmp_path / "stacks"
    folder.mkdir()
    launcher = folder / "start-arducopter"
    launcher.write_text(FAKE_ARDUCOPTER.format(python=sys.executable))
    launcher.chmod(0o755)
    with StackFleet(folder) as fleet:
        (st,) = fleet.start([StackSpawn("ac1", "arducopter", 47.0, 8.0)])
        first, url, ports = st.proc, st.connection, dict(st.ports)
        assert fleet.held(st)
        th = threading.Thread(target=fleet.restart, args=(st,))
        th.start()
        th.join(30)
        assert first.poll() is not None  # the old process was stopped ...
        assert st.proc is not first and (st.connection, st.ports) == (url, ports)  # ... a new one on the same ports
        time.sleep(0.5)
        assert st.alive(), "the restarted stack died with the thread that restarted it"
        assert fleet.held(st)  # held again, as before the restart
        fleet.let_go()
        socket.create_connection(("127.0.0.1", ports["mavlink"]), timeout=2.0).close()
    assert not st.alive()


def _fake_stacks(folder: Path) -> Path:
    """A stacks' folder whose ArduCopter launcher is a process that runs until stopped (its pid in ``folder/pids``)."""
    (folder / "arducopter").mkdir(parents=True)
    for name in ("start-arducopter", "arducopter/arducopter"):
        (folder / name).write_text(f"#!/bin/sh\necho $$ >> {folder / 'pids'}\nexec sleep 600\n")
        (folder / name).chmod(0o755)
    (folder / "arducopter" / "copter.parm").write_text("")
    return folder


def test_gcs_tau_sitl_starts_a_stack_below_each_start_writes_the_fleet_file_and_stops_them_on_ctrl_c(tmp_path: Path) -> None:
    import os
    import signal

    from gcs_tau.flight.fleetfile import load_fleet

    root = Path(__file__).resolve().parent.parent
    fleet_file = tmp_path / "fleet.yaml"
    cmd = [sys.executable, "-m", "gcs_tau", "sitl", str(root / "missions" / "paper-5uav.yaml"), "--sitl-dir",
           str(_fake_stacks(tmp_path / "stacks")), "--fleet-out", str(fleet_file), "--no-wait"]
    env = {**os.environ, "PYTHONPATH": str(root)}
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert wait_for(fleet_file.exists, 30.0), proc.stdout.read().decode() if proc.poll() is not None else "no fleet file"
        fleet = load_fleet(fleet_file)
        assert sorted(fleet) == [f"uav{i}" for i in range(1, 6)]
        assert all(e.connect.startswith("tcp:127.0.0.1:") and e.autopilot == "ardupilot" for e in fleet.values())
        assert len({e.sysid for e in fleet.values()}) == 5
        pids_file = tmp_path / "stacks" / "pids"
        assert wait_for(lambda: pids_file.exists() and len(pids_file.read_text().split()) == 5, 10.0)  # one stack per vehicle
        pids = [int(p) for p in pids_file.read_text().split()]
        assert all(_running(p) for p in pids)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
        assert wait_for(lambda: not any(_running(p) for p in pids), 15.0)  # every stack stopped
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()


def test_gcs_tau_sitl_writes_no_fleet_file_while_a_vehicle_never_becomes_ready(tmp_path: Path) -> None:
    """By default the fleet file is written only once every vehicle answers; a stack that never
    accepts a ground station is reported (exit 1) and stopped."""
    import os

    root = Path(__file__).resolve().parent.parent
    mission = tmp_path / "one.yaml"
    mission.write_text("name: one\norigin: {lat: 47.397742, lon: 8.545594, alt: 32.34}\narrival_time: 10.0\n"
                       "limits: {vmax: 4.0, amax: 2.0}\npaz: {diameter: 2.0, height: 2.0}\nsafe_distance: 1.0\n"
                       "vehicles: [{id: ac1, start: [0, 0, 3], goal: [0, 8, 3]}]\n")
    fleet_file = tmp_path / "fleet.yaml"
    stacks = _fake_stacks(tmp_path / "stacks")
    cmd = [sys.executable, "-m", "gcs_tau", "sitl", str(mission), "--sitl-dir", str(stacks), "--fleet-out", str(fleet_file)]
    r = subprocess.run(cmd, cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(root)}, capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    assert "ac1: nobody accepts on TCP" in r.stderr and not fleet_file.exists()
    pids = [int(p) for p in (stacks / "pids").read_text().split()]
    assert pids and wait_for(lambda: not any(_running(p) for p in pids), 15.0)  # the stack was stopped


def _running(pid: int) -> bool:
    """The process ``pid`` exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_gcs_tau_sitl_without_the_stacks_says_where_it_looked(tmp_path: Path, capsys) -> None:
    from gcs_tau.cli import main

    assert main(["sitl", "missions/paper-5uav.yaml", "--sitl-dir", str(tmp_path / "none"), "--fleet-out", str(tmp_path / "f.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err and not (tmp_path / "f.yaml").exists()


def test_gcs_tau_sitl_warns_when_the_mission_asks_a_closer_track_than_a_stack_keeps() -> None:
    from gcs_tau.commands.sitl import tolerance_warnings

    warned = tolerance_warnings(0.5, {"arducopter", "px4"})
    assert len(warned) == 1 and "PX4 SIH" in warned[0] and "2 m" in warned[0]
    assert tolerance_warnings(2.0, {"arducopter", "px4"}) == []
    assert "ArduCopter SITL" in tolerance_warnings(0.25, {"arducopter"})[0]
