"""Real flight stacks started with ``gcs-tau fly``, and faults: Ctrl-C and SIGTERM to ``fly``, ``fly`` killed
(the stacks' own failsafes take over), a vehicle's process killed mid-flight.

One fleet of two ArduCopter 4.6 SITL and one PX4 1.15 SIH vehicles serves the module, in file
order: the first test starts it one second before ``gcs-tau fly`` (which waits for it to be
ready), the last one kills one of its processes. A test run on its own starts the fleet itself.
``gcs-tau fly`` runs as its own process, as an operator starts it, so that it can be
interrupted and killed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from flyhelp import ROOT, as_terminal_job, assert_log_complete
from realflight import AGAIN, flight_figures, recover, stack_starved

from gcs_tau.flight.log import read_events, read_summary, read_track
from gcs_tau.mavlink.dialect import mavutil
from gcs_tau.mavlink.modes import HOLD_MODE
from gcs_tau.planning.planfile import load_plan
from gcs_tau.sitl.fleet import RealFleet
from gcs_tau.sitl.probe import Probe
from gcs_tau.sitl.ring import AC_TOLERANCE, ORIGIN, PX4_TOLERANCE, ring_mission, start_ring

pytestmark = [pytest.mark.timeout(420), pytest.mark.xdist_group("real-faults")]  # its own fleet: beside the real-stack group

LAYOUT = [("fa1", "arducopter", 30.0), ("fa2", "arducopter", 150.0), ("fp1", "px4", 270.0)]


class Fresh:
    """The module's fleet, started by the first test that needs it."""

    def __init__(self, stacks, ready_fleet) -> None:
        self.stacks = stacks
        self.fleet: RealFleet | None = None
        self._ready = ready_fleet

    def start(self) -> RealFleet:
        if self.fleet is None:
            self.fleet = start_ring(self.stacks, LAYOUT, hold=False)
        return self.fleet

    def ready(self) -> RealFleet:
        """Started and settled (on the ground, disarmed, where it says it stands), no two vehicles
        inside each other's PAZ (else power-cycled on the ring: :meth:`RealFleet.spread_out`), its
        power-cycles in the session summary (the ``ready_fleet`` fixture)."""
        return self._ready(self.start())


@pytest.fixture(scope="module")
def fresh(module_stacks, ready_fleet):
    return Fresh(module_stacks, ready_fleet)


def start_fly(fleet: RealFleet, tmp_path: Path, name: str, *extra: str) -> tuple[subprocess.Popen, Path]:
    """``python -m gcs_tau fly`` on a crossing of the whole fleet, its own process (stdout/stderr to files)."""
    mission = ring_mission(tmp_path / f"{name}.yaml", name, fleet.vehicles, tolerance=PX4_TOLERANCE)
    log = tmp_path / "log"
    cmd = [sys.executable, "-m", "gcs_tau", "fly", str(mission), *fleet.connect_args(), "--yes", "--log", str(log), *extra]
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    out = open(tmp_path / "fly-output.txt", "w")  # noqa: SIM115 - closed with the process, by the caller's wait
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, preexec_fn=as_terminal_job)
    return proc, log


def wait_event(log: Path, name: str, proc: subprocess.Popen, timeout: float = 240.0) -> dict:
    """The first event ``name`` of the flight log, waiting for it (while ``fly`` runs)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for e in read_events(log):
            if e["event"] == name:
                return e
        assert proc.poll() is None, f"fly ended ({proc.returncode}) before {name!r}"
        time.sleep(0.1)
    raise AssertionError(f"no {name!r} event within {timeout:g} s")


def fly_to_mission_start(fresh: Fresh, tmp_path: Path, name: str) -> tuple[RealFleet, subprocess.Popen, Path]:
    """The fleet made ready, and ``fly`` of its crossing started (:func:`start_fly`) and at its mission
    start, where each fault test strikes. Started once more, from where the vehicles then stand,
    if ``fly`` ended before that because a stack failed by itself (:func:`realflight.stack_starved`:
    a PX4 SIH too starved of CPU for its simulated sensors, which then terminates): a machine too
    busy, not the fault under test. The second start decides; its log is ``tmp_path/AGAIN/log``."""
    def started(folder: Path) -> tuple[RealFleet, subprocess.Popen, Path]:
        fleet = fresh.ready()
        proc, log = start_fly(fleet, folder, name)
        try:
            wait_event(log, "mission start", proc)
        except BaseException:
            finish(proc, 10.0)  # ended already, or killed
            raise
        return fleet, proc, log

    try:
        return started(tmp_path)
    except AssertionError:
        log = tmp_path / "log"
        starved = stack_starved(log) if (log / "summary.json").exists() else None
        if starved is None:
            raise
    again = tmp_path / AGAIN
    again.mkdir()
    (again / "starved.txt").write_text(starved + "\n")
    if fresh.fleet is not None:
        recover(fresh.fleet, fresh.fleet.vehicles, starved)  # the vehicle that failed power-cycled
    return started(again)


def finish(proc: subprocess.Popen, timeout: float = 240.0) -> int:
    try:
        return proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def test_fly_completes_against_vehicles_started_a_second_earlier(fresh, tmp_path, real_figures):
    """Nothing but ``gcs-tau fly``: it waits, with a live status line, until every vehicle is ready."""
    t0 = time.monotonic()
    fleet = fresh.start()  # ArduCopter boots on its first client: gcs-tau itself
    time.sleep(1.0)
    proc, log = start_fly(fleet, tmp_path, "cold", "--end", "land")
    code = finish(proc, 300)
    output = (tmp_path / "fly-output.txt").read_text()
    fig = flight_figures(log)
    real_figures(f"cold start, fly 1 s after the stacks ({time.monotonic() - t0:.0f} s in all)", fig)
    assert code == 0, output[-3000:]
    assert fig["status"] == "completed"
    # it waited for them, saying for what
    assert "[ready]" in output and "position estimate" in output and "every vehicle ready after" in output
    ready = {vid: v["ready_s"] for vid, v in fig["vehicles"].items()}
    assert all(r is not None for r in ready.values())
    assert min(ready["fa1"], ready["fa2"]) > 15.0  # ArduCopter needs its EKF origin (~20 s) and EKF3 on GPS (~42 s)
    for vid, v in fig["vehicles"].items():
        assert v["max"] <= PX4_TOLERANCE, (vid, v)
    assert_log_complete(log, list(fig["vehicles"]))


def interrupt_mid_mission(fresh: Fresh, tmp_path: Path, real_figures, sig: signal.Signals, reason: str) -> None:
    """``fly`` sent ``sig`` mid-mission: exit 1, the log finished as an abort for ``reason``, every vehicle
    in its hold mode, confirmed."""
    _fleet, proc, log = fly_to_mission_start(fresh, tmp_path, sig.name.lower())
    try:
        time.sleep(2.0)
        proc.send_signal(sig)
    finally:
        code = finish(proc)
    s = read_summary(log)
    real_figures(f"{sig.name} to fly mid-mission (abort hold expected)", flight_figures(log))
    assert code == 1 and s["status"] == "aborted" and s["abort_reason"] == reason, (code, s["status"], s["abort_reason"])
    for vid, v in s["vehicles"].items():
        ab = v["abort_action"]
        assert ab["action"] == "hold" and ab["accepted"] and ab["confirmed"], (vid, ab)
        assert ab["mode"] == HOLD_MODE[v["autopilot"]], (vid, ab)
    assert_log_complete(log, list(s["vehicles"]))


def test_ctrl_c_to_fly_sends_every_vehicle_to_its_hold_mode(fresh, tmp_path, real_figures):
    interrupt_mid_mission(fresh, tmp_path, real_figures, signal.SIGINT, "operator interrupt (Ctrl-C)")


def test_sigterm_to_fly_sends_every_vehicle_to_its_hold_mode(fresh, tmp_path, real_figures):
    """What ``kill``, ``timeout``, systemd and CI runners send: the same abort as Ctrl-C, the signal named."""
    interrupt_mid_mission(fresh, tmp_path, real_figures, signal.SIGTERM, "operator interrupt (SIGTERM)")


def test_killing_fly_leaves_each_vehicle_to_its_own_failsafe(fresh, tmp_path):
    """``fly`` SIGKILLed mid-mission: no abort command, no more setpoints or heartbeats. Measured:
    ArduCopter stays in GUIDED and moves its target on with the last setpoint's velocity and
    acceleration until GUID_TIMEOUT (which ``fly`` set to 1 s for the flight; with its default 3 s one
    climbing at 0.8 m/s, 1.2 m/s^2 went 13.8 m up, another ended 1.2 m above the ground), then stops
    there, in the air; PX4 leaves OFFBOARD ~1 s after the last setpoint (COM_OF_LOSS_T) for Position
    mode (COM_OBL_RC_ACT 0) and, having no RC, lands where it is and disarms."""
    fleet, proc, log = fly_to_mission_start(fresh, tmp_path, "sigkill")
    try:
        time.sleep(1.0)  # mid-mission, still slow: the vehicles stay near the ring
        proc.kill()
        killed = time.monotonic()
        killed_unix = time.time()
    finally:
        finish(proc)
    s = read_summary(log)
    assert s["status"] == "running"  # nothing more was written: the log stops where fly died
    events = read_events(log)
    timeouts = {e["vehicle"]: (e["param"], e["now"]) for e in events if e["event"] == "setpoint timeout"}
    assert timeouts == {v.id: ("GUID_TIMEOUT" if v.stack.kind == "arducopter" else "COM_OF_LOSS_T", 1.0) for v in fleet.vehicles}
    t_kill = killed_unix - next(e["epoch_unix"] for e in events if e["event"] == "epoch")  # mission s
    plan = load_plan(log / "plan.json")
    seen: dict[str, list[tuple[float, str, bool, np.ndarray]]] = {}

    def watch(v) -> None:  # every vehicle at once: ArduCopter for 12 s after the kill, PX4 until it disarmed (at most 30 s)
        with Probe(v.stack, ORIGIN, timeout=10.0) as p:
            rows = []
            px4 = v.stack.kind == "px4"
            while time.monotonic() < killed + (30.0 if px4 else 12.0):
                hb = p.wait("HEARTBEAT")
                pos = p.position(timeout=3.0, settled=False)
                rows.append((time.monotonic() - killed, str(mavutil.mode_string_v10(hb)), bool(hb.base_mode & 128), pos))
                if px4 and not rows[-1][2] and rows[-1][0] >= 3.0:
                    break
            seen[v.id] = rows

    threads = [threading.Thread(target=watch, args=(v,)) for v in fleet.vehicles]
    for th in threads:
        th.start()
    for th in threads:
        th.join(45)
    assert set(seen) == {v.id for v in fleet.vehicles}
    for vid, rows in seen.items():
        kind = fleet.pick(vid)[0].stack.kind
        if kind == "arducopter":
            assert all(mode == "GUIDED" and armed for _, mode, armed, _ in rows), (vid, rows)
            last = [pos for t, _, _, pos in rows if t >= rows[-1][0] - 2.0]
            assert np.ptp(np.array(last), axis=0).max() < 0.3, (vid, last)  # it holds still
            # where 1 s of the last setpoint's velocity and acceleration took its target, and its braking
            # from there (ArduCopter's 2.5 m/s^2), from where the plan was in the last half second
            pos, vel, acc = plan.trajectories[vid].state(np.linspace(t_kill - 0.5, t_kill, 11))
            v_end = np.linalg.norm(vel + acc, axis=1)
            reach = float(np.max(np.linalg.norm(vel, axis=1) + 0.5 * np.linalg.norm(acc, axis=1) + v_end ** 2 / 5.0))
            moved = float(np.min(np.linalg.norm(pos - rows[-1][3], axis=1)))
            heights = [(round(t, 1), round(float(p[2]), 2)) for t, _, _, p in rows]
            assert moved <= reach + AC_TOLERANCE, (vid, moved, reach, heights)
            assert rows[-1][3][2] > 1.0, (vid, heights)  # in the air
        else:
            posctl = [t for t, mode, _, _ in rows if mode == "POSCTL"]
            assert posctl and posctl[0] <= 3.0, (vid, [(round(t, 1), m) for t, m, _, _ in rows])
            descent = [(round(t, 1), m, armed, round(float(pos[2]), 2)) for t, m, armed, pos in rows[-12:]]
            # landed and disarmed: PX4's land detector disarmed it on the ground, where SIH's altitude estimate
            # drifts (0.65-0.82 m seen on CI after a landing from 2.5 m)
            assert not rows[-1][2] and rows[-1][3][2] < 1.0, (vid, descent)
    fleet.settle()


def test_a_vehicle_process_killed_mid_flight_aborts_every_other_within_1_5_s(fresh, tmp_path, real_figures):
    fleet, proc, log = fly_to_mission_start(fresh, tmp_path, "crash")
    victim = fleet.pick("fa2")[0]
    try:
        time.sleep(3.0)
        victim.stack.kill()
        code = finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    s = read_summary(log)
    real_figures("fa2's process killed mid-flight (abort expected)", flight_figures(log))
    assert code == 1 and s["status"] == "aborted" and s["abort_reason"].startswith("link lost: fa2 silent"), s["abort_reason"]
    abort_t = next(e["mission_time"] for e in read_events(log) if e["event"] == "abort")
    for vid, v in s["vehicles"].items():
        ab = v["abort_action"]
        if vid == "fa2":
            assert not ab["acknowledged"]
            continue
        assert ab["confirmed"] and ab["mode"] == HOLD_MODE[v["autopilot"]], (vid, ab)
        tr = read_track(log / "track" / f"{vid}.csv")
        held = [t for t, mode in zip(tr.t, tr.mode, strict=True) if t >= abort_t and mode == HOLD_MODE[v["autopilot"]]]
        assert held and held[0] - abort_t <= 1.5, (vid, held[:1], abort_t)
    assert_log_complete(log, list(s["vehicles"]))
