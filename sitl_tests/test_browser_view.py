"""In a real browser (headless Chromium): the interactive plan page, the replay view and the live view of a
simulated flight draw every vehicle, move them, and need no network.

Chromium runs one page at a time at nice +10 (see ``chromium.py``); the tests are skipped with
the reason where Chromium cannot be had. The fleet view reads server-sent events, which virtual time
cannot run, so its pages are opened in real time (``run_live``) until they drew enough snapshots.
"""

from __future__ import annotations

import json
import os
import re
import selectors
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from chromium import NO_CHROMIUM, changed_fraction, chromium_binary, drawn_fraction, run_chromium, run_live
from flyhelp import ROOT, fly_cli, plan_copy, target_args

from gcs_tau.planning.planfile import load_plan

pytestmark = pytest.mark.skipif(chromium_binary() is None, reason=NO_CHROMIUM)

PAGE_BUDGET_MS = 15000
"""Page time for the plan page (5.4 MB, WebGL on the CPU) to load, draw and jump to its #t."""

DRAWN_UPDATES = 20
"""Snapshots the fleet view must have drawn before it is read (pushed at 10 Hz: about 2 s of stream)."""
DRAWN = "JSON.parse(document.getElementById('view-drawn').textContent)"
"""The page's account of what it drew last (JavaScript)."""
ENOUGH = f"({DRAWN}.updates || 0) >= {DRAWN_UPDATES}"


def test_the_plan_page_draws_every_vehicle_and_moves_them_offline(tmp_path: Path) -> None:
    plan_file = plan_copy(tmp_path)
    plan = load_plan(plan_file)
    page = tmp_path / "view.html"
    assert fly_cli("plot", str(plan_file), "-o", str(page)) == 0
    runs = {}
    for t in (5.0, 25.0):
        runs[t] = run_chromium(f"{page.as_uri()}#t={t:g}", budget_ms=PAGE_BUDGET_MS, screenshot=tmp_path / f"t{t:g}.png",
                               no_network=True)
    ids = list(plan.trajectories)
    positions = {}
    for t, run in runs.items():
        drawn = run.json_in("gcs-tau-drawn")
        assert drawn["frame"] == f"{t:.2f}"
        assert drawn["vehicles"] == ids
        for name in [*ids, "vehicles (planned position)", "PAZ (Eq. 13 ellipsoid)", "start", "goal"]:
            assert name in drawn["traces"]
        assert any(n.startswith("closest pair uav") for n in drawn["traces"])
        # each vehicle drawn where its plan is at t (ENU: display = mission frame; float32 in the page)
        want = np.stack([tr.state(np.array([t]))[0][0] for tr in plan.trajectories.values()])
        positions[t] = np.array(drawn["positions"], float)
        assert np.allclose(positions[t], want, atol=1e-3)
        # nothing loaded from elsewhere
        assert not re.search(r"""<(script|link|img|iframe)[^>]*\s(src|href)\s*=\s*["']?(https?:)?//""", run.dom)
        assert run.screenshot is not None and drawn_fraction(run.screenshot) > 0.02
    assert (np.linalg.norm(positions[25.0] - positions[5.0], axis=1) > 1.0).all()
    assert changed_fraction(runs[5.0].screenshot, runs[25.0].screenshot) > 0.002


def test_the_network_is_really_off_for_the_browser(tmp_path: Path) -> None:
    """The control for the test above: a page that needs plotly from the network gets nothing here."""
    probe = tmp_path / "probe.html"
    probe.write_text('<!DOCTYPE html><html><head><script src="https://cdn.plot.ly/plotly-3.0.1.min.js"></script></head>'
                     '<body><pre id="probe"></pre><script>document.getElementById("probe").textContent = '
                     'JSON.stringify({plotly: typeof Plotly !== "undefined"});</script></body></html>')
    run = run_chromium(probe.as_uri(), budget_ms=3000, no_network=True)
    assert run.json_in("probe") == {"plotly": False}


def _serve(log: Path, *args: str) -> tuple[subprocess.Popen[str], str]:
    """``gcs-tau view LOG --port 0 ...`` in its own process group, and the address it printed."""
    return _started(["view", str(log), "--port", "0", *args], r"view at (http://127\.0\.0\.1:\d+/)")


def _started(argv: list[str], printed: str) -> tuple[subprocess.Popen[str], str]:
    """``gcs-tau ARGV`` in its own process group, and the address it printed (regex ``printed``, group 1)."""
    proc = subprocess.Popen([sys.executable, "-m", "gcs_tau", *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True, cwd=ROOT)
    assert proc.stdout is not None
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + 60.0
    seen = ""
    while time.monotonic() < deadline:
        if not sel.select(timeout=1.0):
            if proc.poll() is not None:
                break
            continue
        line = proc.stdout.readline()
        if not line:
            break
        seen += line
        m = re.search(printed, line)
        if m:
            sel.close()
            return proc, m.group(1)
    sel.close()
    _stop(proc)
    pytest.fail(f"gcs-tau {argv[0]} printed no address in 60 s: {seen[-1000:]}")


def _stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    if proc.stdout is not None:
        proc.stdout.close()


def test_the_replay_view_shows_every_vehicle_and_moves(tmp_path: Path) -> None:
    plan_file = plan_copy(tmp_path)
    log = tmp_path / "log"
    assert fly_cli("fly", str(plan_file), *target_args("sim"), "--yes", "--log", str(log)) == 0
    ids = list(load_plan(plan_file).trajectories)
    # from the mission's 5th second at a quarter of its pace: mid-flight for the two runs below
    proc, url = _serve(log, "--start", "5", "--speed", "0.25")
    try:
        first = run_live(url, until=ENOUGH, screenshot=tmp_path / "view1.png")
        second = run_live(url, until=ENOUGH, screenshot=tmp_path / "view2.png")
    finally:
        _stop(proc)
    a, b = first.json_in("view-drawn"), second.json_in("view-drawn")
    for drawn in (a, b):
        assert drawn["vehicles"] == ids and drawn["reported"] == ids  # every vehicle, at its reported position
        assert 5.0 <= drawn["t"] < 40.0 and drawn["abort"] is None
        # pushed, not polled: each update a new snapshot of the stream (the newest when the page was behind)
        assert drawn["received"] >= drawn["updates"] >= DRAWN_UPDATES
    assert b["t"] > a["t"]
    moved = np.linalg.norm(np.array(b["positions"], float) - np.array(a["positions"], float), axis=1)
    assert (moved > 0.1).all()
    assert first.screenshot is not None and second.screenshot is not None
    assert drawn_fraction(first.screenshot) > 0.02
    assert changed_fraction(first.screenshot, second.screenshot) > 0.001


def _state(url: str) -> dict[str, object]:
    with urllib.request.urlopen(url + "state.json", timeout=10) as r:
        return dict(json.loads(r.read()))


def _wait_for(proc: subprocess.Popen[str], url: str, t: float) -> None:
    """Until the live view reports the mission at mission time ``t`` s or later (within 120 s)."""
    deadline = time.monotonic() + 120.0
    while True:
        state = _state(url)
        if state["status"] == "mission" and float(state["t"]) >= t:  # type: ignore[arg-type]
            return
        assert proc.poll() is None and time.monotonic() < deadline, f"the flight never reached mission time {t:g} s: {state['status']}"
        time.sleep(0.2)


def test_the_live_view_shows_every_vehicle_moving_during_the_flight(tmp_path: Path) -> None:
    """``fly --view 127.0.0.1:0``: mid-flight, the page draws every vehicle where it reported it was, and they move;
    the flight flies on with the page open until the operator stops it."""
    plan_file = plan_copy(tmp_path)
    ids = list(load_plan(plan_file).trajectories)
    log = tmp_path / "log"
    # the 42 s mission at a quarter of real time (about 170 s): two browser runs mid-flight however slow a loaded
    # machine makes them (one took 46 s in CI beside the suite); the operator's Ctrl-C ends it after them
    proc, url = _started(["fly", str(plan_file), "--sim", "--speedup", "0.25",
                          "--yes", "--log", str(log), "--view", "127.0.0.1:0"], r"live view \(read-only\) at (http://127\.0\.0\.1:\d+/)")
    try:
        _wait_for(proc, url, 3.0)  # 3 s into the mission: every vehicle moves >= 0.5 m a mission second
        first = run_live(url, until=ENOUGH, screenshot=tmp_path / "live1.png")
        _wait_for(proc, url, first.json_in("view-drawn")["t"] + 1.5)
        second = run_live(url, until=ENOUGH, screenshot=tmp_path / "live2.png")
        assert proc.poll() is None and _state(url)["status"] == "mission"  # the view did not get in the flight's way
        os.killpg(proc.pid, signal.SIGINT)  # the operator stops the flight
        code = proc.wait(timeout=120)
    finally:
        _stop(proc)
    s = json.loads((log / "summary.json").read_text())
    assert code == 1 and s["status"] == "aborted" and s["abort_reason"] == "operator interrupt (Ctrl-C)", s["reason"]
    assert all(v["abort_action"]["confirmed"] for v in s["vehicles"].values())
    a, b = first.json_in("view-drawn"), second.json_in("view-drawn")
    for drawn in (a, b):
        assert drawn["vehicles"] == ids and drawn["reported"] == ids and drawn["abort"] is None
        assert drawn["received"] >= drawn["updates"] >= DRAWN_UPDATES
    assert 3.0 <= a["t"] < a["t"] + 1.5 <= b["t"] < 42.0
    moved = np.linalg.norm(np.array(b["positions"], float) - np.array(a["positions"], float), axis=1)
    assert (moved > 0.1).all()
    assert first.screenshot is not None and second.screenshot is not None
    assert drawn_fraction(first.screenshot) > 0.02
    assert changed_fraction(first.screenshot, second.screenshot) > 0.001
    # the live fields a replay does not have
    assert b"link age s" in (second.dom.encode()) and b"battery %" in second.dom.encode()
