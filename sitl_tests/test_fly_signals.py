"""Signals to ``gcs-tau fly``/``replay``/``sim`` started the way a script starts them: a background process
in its own session (no terminal), stdin /dev/null, output to a file. SIGTERM, SIGHUP and SIGINT (with SIGINT
ignored, as a shell starts background jobs) abort every vehicle in the air, confirmed and logged with the
signal named; before arming they end in a refusal log; a second signal does not cut the abort short;
``gcs-tau sim`` ends cleanly. Only the started process is signalled, never the test runner's group."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from flyhelp import FLY_SPEEDUP, PAPER5, ROOT, assert_log_complete, event_names, plan_copy, sim_track, summary

from gcs_tau.mavlink.modes import HOLD_MODE

WAIT = 180.0
"""Wall s: the longest any step of these tests waits (the flight, the abort, the exit)."""


def start_job(cmd: list[str], out: Path, *, sigint_ignored: bool = False) -> subprocess.Popen:
    """``cmd`` as a script's background job: its own session, stdin /dev/null, stdout+stderr to ``out``;
    SIGTERM and SIGHUP at their defaults, SIGINT ignored when ``sigint_ignored`` (what ``cmd &`` gives it)."""

    def preexec() -> None:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_IGN if sigint_ignored else signal.SIG_DFL)

    with open(out, "w") as f:
        return subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                                start_new_session=True, preexec_fn=preexec)


def wait_for(job: subprocess.Popen, seen, what: str) -> None:
    """Poll ``seen()`` until true while ``job`` runs (bounded by :data:`WAIT`)."""
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        if seen():
            return
        assert job.poll() is None, f"the job ended ({job.returncode}) before {what}"
        time.sleep(0.05)
    raise AssertionError(f"no {what} within {WAIT:g} s")


def logged(log: Path, event: str):
    events = log / "events.jsonl"
    return lambda: events.exists() and f'"event": "{event}"' in events.read_text()


def finish(job: subprocess.Popen) -> int:
    """The job's exit status (bounded wait); killed with its whole session (its own group) if it hangs."""
    try:
        return job.wait(timeout=WAIT)
    finally:
        if job.poll() is None:
            os.killpg(job.pid, signal.SIGKILL)
            job.wait()


def fly_cmd(log: Path, source: Path, *extra: str, command: str = "fly") -> list[str]:
    return [sys.executable, "-m", "gcs_tau", command, str(source), "--sim", "--speedup", str(FLY_SPEEDUP), "--yes", "--log", str(log),
            *extra]


def assert_aborted_by(log: Path, code: int, reason: str) -> None:
    """Exit 1, the log finished as an abort for ``reason``, every vehicle's hold confirmed (and seen by the simulator)."""
    s = summary(log)
    assert code == 1, code
    assert s["status"] == "aborted" and s["reason"] == s["abort_reason"] == reason, (s["status"], s["reason"])
    assert s["abort_mission_time"] is not None and s["abort_mission_time"] >= 0.0
    for vid, v in s["vehicles"].items():
        ab = v["abort_action"]
        assert ab["action"] == "hold" and ab["accepted"] and ab["confirmed"], (vid, ab)
        assert ab["mode"] == HOLD_MODE[v["autopilot"]], (vid, ab)
        assert HOLD_MODE[v["autopilot"]] in set(sim_track(log, vid)["mode"]), vid
    assert event_names(log).count("abort result") == len(s["vehicles"]) == 5
    assert_log_complete(log, list(s["vehicles"]))


@pytest.mark.parametrize(("sig", "sigint_ignored", "command", "reason"), [
    (signal.SIGTERM, False, "fly", "operator interrupt (SIGTERM)"),
    (signal.SIGHUP, False, "replay", "operator interrupt (SIGHUP)"),
    (signal.SIGINT, True, "fly", "operator interrupt (Ctrl-C)"),
], ids=["sigterm-fly-mission", "sighup-replay", "sigint-while-ignored"])
def test_a_signal_mid_mission_aborts_every_vehicle_confirmed_and_logged(sig, sigint_ignored, command, reason, tmp_path):
    log = tmp_path / "log"
    source = PAPER5 if command == "fly" and sig == signal.SIGTERM else plan_copy(tmp_path)  # the mission itself once (planned by fly)
    job = start_job(fly_cmd(log, source, command=command), tmp_path / "out.txt", sigint_ignored=sigint_ignored)
    try:
        wait_for(job, logged(log, "mission start"), "the mission start")
        time.sleep(0.5)
        job.send_signal(sig)
    finally:
        code = finish(job)
    assert_aborted_by(log, code, reason)
    assert f"ABORT: {reason}" in (tmp_path / "out.txt").read_text()


def test_a_second_signal_does_not_cut_the_abort_short(tmp_path):
    """SIGTERM twice, 0.1 s apart, over links with 150 ms of latency (an abort that takes a few tenths of a
    second): the second is said on the console, the abort completes as for one."""
    log = tmp_path / "log"
    job = start_job(fly_cmd(log, plan_copy(tmp_path), "--sim-latency", "150"), tmp_path / "out.txt")
    try:
        wait_for(job, logged(log, "mission start"), "the mission start")
        time.sleep(0.5)
        job.send_signal(signal.SIGTERM)
        time.sleep(0.1)
        job.send_signal(signal.SIGTERM)
    finally:
        code = finish(job)
    assert_aborted_by(log, code, "operator interrupt (SIGTERM)")
    said = [line for line in (tmp_path / "out.txt").read_text().splitlines() if "not cut short" in line]
    assert said and "SIGTERM" in said[0], said


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT], ids=["sigterm", "sighup", "sigint-while-ignored"])
def test_a_signal_before_arming_ends_fly_with_a_refusal_log_naming_it(sig, tmp_path):
    """The vehicles' shared link stays silent (a socket that never answers): fly waits for their heartbeats,
    nothing can have been armed when the signal comes."""
    log = tmp_path / "log"
    plan = plan_copy(tmp_path)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        url = f"udpout:127.0.0.1:{silent.getsockname()[1]}"
        connect = [a for v in range(1, 6) for a in ("--connect", f"uav{v}={url}@{v}")]  # one shared, silent link
        cmd = [sys.executable, "-m", "gcs_tau", "fly", str(plan), *connect, "--yes", "--log", str(log)]
        job = start_job(cmd, tmp_path / "out.txt", sigint_ignored=sig == signal.SIGINT)
        try:
            wait_for(job, logged(log, "start"), "the flight log")
            job.send_signal(sig)
        finally:
            code = finish(job)
    s = summary(log)
    label = "Ctrl-C" if sig == signal.SIGINT else sig.name
    assert code == 1 and s["status"] == "refused", (code, s["status"])
    assert s["reason"] == f"operator interrupt ({label}) before arming: no vehicle was armed", s["reason"]
    names = event_names(log)
    assert "refused" in names and names[-1] == "log closed" and "arm" not in names and "abort" not in names


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT], ids=["sigterm", "sighup", "sigint-while-ignored"])
def test_gcs_tau_sim_stops_on_a_signal_and_leaves_nothing_behind(sig, tmp_path):
    """Exit 0; every vehicle's record written (the engine closed), its ports free again, no process left in its session."""
    record = tmp_path / "record"
    out = tmp_path / "out.txt"
    job = start_job([sys.executable, "-m", "gcs_tau", "sim", "--vehicles", "3", "--autopilot", "px4", "--record", str(record)], out,
                    sigint_ignored=sig == signal.SIGINT)
    try:
        wait_for(job, lambda: out.read_text().count("sysid=") == 3, "the vehicles' connection lines")
        time.sleep(0.5)
        job.send_signal(sig)
    finally:
        code = finish(job)
    assert code == 0, out.read_text()[-2000:]
    lines = [line for line in out.read_text().splitlines() if "sysid=" in line]
    ports = [int(line.split()[3].rsplit(":", 1)[1]) for line in lines]
    for port in ports:  # closed: the port binds again
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", port))
    assert sorted(p.stem for p in record.glob("*.csv")) == [line.split()[0] for line in lines]
    with pytest.raises(ProcessLookupError):
        os.killpg(job.pid, 0)  # its session's group is empty
