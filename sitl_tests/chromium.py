"""Headless Chromium for the browser tests (not a test module): find it, run it bounded in time, kill what it started.

Chromium is the Debian package ``chromium`` (``.ci/run`` installs it when it is missing;
``$GCS_TAU_CHROMIUM`` names another binary). Where it cannot be had, or cannot start here,
the tests that need it are skipped with the reason. Every run gets its own profile folder,
its own process group (killed at the end, whatever happened), a virtual time budget (the
page's clock runs as fast as the page can be drawn, so a loaded machine makes it slower,
never wrong) and a wall-clock bound. WebGL (plotly's 3D) is drawn by SwiftShader, on the CPU.

A page that streams (the fleet view reads server-sent events) never lets virtual time run: an open
response pauses it, and without one the budget is spent in a blink of wall time. :func:`run_live` opens
such a page in real time instead, driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``:
no extra package), until a condition the test gives holds in the page (checked every
:data:`LIVE_CHECK_S` s, a generous wall bound on it, so a loaded machine makes it slower, never wrong).
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import functools
import html
import json
import os
import re
import select
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

WALL_LIMITS_S = (120.0, 240.0)
"""The longest each try of one browser run may take (a loaded 2-core machine took 35-48 s for a 5.4 MB page).
Headless Chromium with ``--virtual-time-budget`` can hang: it never finished a frame-driven replay page
(branch ``view2``, not on main) once in ~35 hand runs and in both suite runs of 2026-12-25; no hang is
recorded on main's pages. A run that hangs is killed and tried once more in a fresh profile; a second hang fails."""

FLAGS = (
    "--headless=new", "--no-sandbox",  # the tests run as root in CI: Chromium's sandbox refuses root
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",  # WebGL on the CPU (no GPU here)
    "--no-first-run", "--no-default-browser-check", "--disable-extensions", "--disable-background-networking",
    "--disable-sync", "--disable-component-update", "--mute-audio", "--hide-scrollbars",
    # no network but loopback: every request to elsewhere goes to a proxy that does not exist
    # (Chromium never proxies loopback addresses, so a page served on 127.0.0.1 still loads)
    "--proxy-server=127.0.0.1:1",
)


NO_CHROMIUM = "no Chromium (the Debian package chromium; .ci/run installs it, $GCS_TAU_CHROMIUM names another): the browser tests need one"


def chromium_binary() -> str | None:
    """The Chromium to run, or None."""
    named = os.environ.get("GCS_TAU_CHROMIUM")
    if named:
        return shutil.which(named) or (named if Path(named).is_file() else None)
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


@functools.cache
def can_unshare_network() -> bool:
    """Whether ``unshare -n`` (a new network namespace: no network at all, loopback down) works here."""
    tool = shutil.which("unshare")
    if tool is None:
        return False
    try:
        return subprocess.run([tool, "-n", "true"], capture_output=True, timeout=10).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


@dataclass(frozen=True)
class Run:
    """One browser run: the DOM after the page ran (``--dump-dom``) and the screenshot's path (or None)."""

    dom: str
    screenshot: Path | None

    def json_in(self, element_id: str) -> Any:
        """The JSON text of the element ``<pre id=element_id>`` of the DOM, parsed."""
        m = re.search(rf'<pre id="{re.escape(element_id)}"[^>]*>(.*?)</pre>', self.dom, re.S)
        assert m is not None, f"no #{element_id} in the page's DOM"
        return json.loads(html.unescape(m.group(1)))


def run_chromium(url: str, *, budget_ms: int, screenshot: Path | None = None, size: tuple[int, int] = (1300, 1000),
                 no_network: bool = False) -> Run:
    """Open ``url`` headless for ``budget_ms`` ms of page time; return its DOM (and a PNG at ``screenshot``).

    ``no_network`` runs it in a new network namespace too (when ``unshare -n`` works here).
    Skips the test when there is no Chromium; fails it when Chromium does not finish in either try of
    :data:`WALL_LIMITS_S`. Every process it started is killed before it returns."""
    binary = chromium_binary()
    if binary is None:
        pytest.skip(NO_CHROMIUM)
    for limit in WALL_LIMITS_S:
        run = _run_once(binary, url, limit, budget_ms=budget_ms, screenshot=screenshot, size=size, no_network=no_network)
        if run is not None:
            return run
    pytest.fail(f"Chromium did not finish {url} within {' s, then '.join(f'{x:g}' for x in WALL_LIMITS_S)} s (tried twice)")


def _run_once(binary: str, url: str, limit: float, *, budget_ms: int, screenshot: Path | None, size: tuple[int, int],
              no_network: bool) -> Run | None:
    """One try of :func:`run_chromium`: None when Chromium did not finish within ``limit`` wall s."""
    if screenshot is not None:
        screenshot.unlink(missing_ok=True)  # not a hung try's
    profile = Path(tempfile.mkdtemp(prefix="gcs-tau-chromium-"))
    cmd = [binary, *FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
           f"--virtual-time-budget={budget_ms}", "--dump-dom"]
    if screenshot is not None:
        cmd.append(f"--screenshot={screenshot}")
    cmd.append(url)
    if no_network and can_unshare_network():
        cmd = [str(shutil.which("unshare")), "-n", *cmd]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            cwd=profile, preexec_fn=lambda: os.nice(10))
    try:
        out, err = proc.communicate(timeout=limit)
    except subprocess.TimeoutExpired:
        return None
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # its zygote, GPU and renderer processes too
        proc.wait(timeout=10)
        shutil.rmtree(profile, ignore_errors=True)
    if proc.returncode != 0 or not out.strip():
        tail = "\n".join(err.strip().splitlines()[-5:])
        if "Running as root without --no-sandbox" in err or "cannot open display" in err:
            pytest.skip(f"Chromium cannot start here: {tail}")
        pytest.fail(f"Chromium exited {proc.returncode} on {url}: {tail}")
    return Run(out, screenshot if screenshot is not None and screenshot.exists() else None)


def changed_fraction(a: Path, b: Path, box: tuple[int, int, int, int] | None = None) -> float:
    """The fraction of pixels that differ between two screenshots of one size (inside ``box``, left, top, right, bottom)."""
    import numpy as np
    from PIL import Image

    ia, ib = (np.asarray(Image.open(p).convert("RGB"), dtype=np.int16) for p in (a, b))
    assert ia.shape == ib.shape
    if box is not None:
        ia, ib = (x[box[1]:box[3], box[0]:box[2]] for x in (ia, ib))
    return float((np.abs(ia - ib).sum(axis=-1) > 30).mean())


def drawn_fraction(a: Path) -> float:
    """The fraction of a screenshot's pixels that are not (nearly) white: an empty page is ~0."""
    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(a).convert("RGB"), dtype=np.int16)
    return float((img.sum(axis=-1) < 3 * 235).mean())


LIVE_CHECK_S = 0.2
"""Wall s between two checks of :func:`run_live`'s condition."""
LIVE_LIMIT_S = 180.0
"""The longest :func:`run_live` waits for its condition (a loaded machine loads plotly's 3.5 MB in 5-40 s)."""


class _Pipe:
    """The DevTools protocol on Chromium's ``--remote-debugging-pipe`` (JSON messages ended by a NUL byte)."""

    def __init__(self, write_fd: int, read_fd: int) -> None:
        self.write_fd, self.read_fd, self.buf, self.next_id = write_fd, read_fd, b"", 0

    def call(self, method: str, params: dict[str, Any] | None = None, session: str | None = None,
             timeout: float = 60.0) -> dict[str, Any]:
        self.next_id += 1
        msg: dict[str, Any] = {"id": self.next_id, "method": method, "params": params or {}}
        if session is not None:
            msg["sessionId"] = session
        os.write(self.write_fd, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            while b"\0" in self.buf:
                raw, self.buf = self.buf.split(b"\0", 1)
                got = json.loads(raw)
                if got.get("id") == self.next_id:
                    if "error" in got:
                        raise RuntimeError(f"{method}: {got['error']}")
                    return dict(got.get("result", {}))
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.read_fd], [], [], left)[0]:
                raise TimeoutError(f"Chromium did not answer {method} in {timeout:g} s")
            chunk = os.read(self.read_fd, 1 << 20)
            if not chunk:
                raise RuntimeError(f"Chromium closed its pipe (at {method})")
            self.buf += chunk


def _pipe_fds(read_fd: int, write_fd: int) -> None:
    """In the browser's process before it starts: nice +10, its DevTools pipe on fds 3 and 4 (``dup2`` makes them
    inheritable; every other fd of this process is not, PEP 446, so ``close_fds=False`` passes only these)."""
    os.nice(10)
    high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (read_fd, write_fd)]  # apart from 3 and 4 whatever they were
    os.dup2(high[0], 3)
    os.dup2(high[1], 4)


def run_live(url: str, *, until: str, screenshot: Path | None = None, size: tuple[int, int] = (1300, 1000),
             no_network: bool = False, limit_s: float = LIVE_LIMIT_S) -> Run:
    """Open ``url`` headless in real time until the JavaScript expression ``until`` is true in the page; return
    its DOM then (and a PNG at ``screenshot``). ``no_network`` as :func:`run_chromium`. Skips the test when
    there is no Chromium; fails it when ``until`` does not hold within ``limit_s`` wall s. Every process it
    started is killed before it returns."""
    binary = chromium_binary()
    if binary is None:
        pytest.skip(NO_CHROMIUM)
    if screenshot is not None:
        screenshot.unlink(missing_ok=True)
    profile = Path(tempfile.mkdtemp(prefix="gcs-tau-chromium-"))
    to_chrome, from_chrome = os.pipe(), os.pipe()  # Chromium reads commands on its fd 3, answers on its fd 4
    args = [binary, *FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}", "--remote-debugging-pipe", url]
    cmd = args
    if no_network and can_unshare_network():
        cmd = [str(shutil.which("unshare")), "-n", *cmd]
    err_file = (profile / "stderr.txt").open("wb")
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err_file,
                            start_new_session=True, cwd=profile, close_fds=False,
                            preexec_fn=lambda: _pipe_fds(to_chrome[0], from_chrome[1]))
    os.close(to_chrome[0])
    os.close(from_chrome[1])
    pipe = _Pipe(to_chrome[1], from_chrome[0])
    try:
        deadline = time.monotonic() + limit_s
        try:
            session = None
            while session is None:
                pages = [t for t in pipe.call("Target.getTargets")["targetInfos"] if t["type"] == "page"]
                if pages:
                    session = pipe.call("Target.attachToTarget", {"targetId": pages[0]["targetId"], "flatten": True})["sessionId"]
                elif time.monotonic() > deadline:
                    pytest.fail(f"Chromium opened no page for {url} in {limit_s:g} s")
                else:
                    time.sleep(LIVE_CHECK_S)

            def evaluate(expression: str) -> Any:
                got = pipe.call("Runtime.evaluate", {"expression": expression, "returnByValue": True}, session)
                return got.get("result", {}).get("value")

            while not evaluate(f"Boolean({until})"):
                if time.monotonic() > deadline:
                    pytest.fail(f"{until} did not hold in {url} within {limit_s:g} s")
                time.sleep(LIVE_CHECK_S)
            dom = str(evaluate("document.documentElement.outerHTML"))
            if screenshot is not None:
                png = pipe.call("Page.captureScreenshot", {"format": "png"}, session)["data"]
                screenshot.write_bytes(base64.b64decode(png))
        except (RuntimeError, TimeoutError) as err:
            tail = "\n".join((profile / "stderr.txt").read_text(errors="replace").strip().splitlines()[-5:])
            if "Running as root without --no-sandbox" in tail or "cannot open display" in tail:
                pytest.skip(f"Chromium cannot start here: {tail}")
            pytest.fail(f"Chromium on {url}: {err}: {tail}")
    finally:
        with contextlib.suppress(OSError):
            os.close(to_chrome[1])
        with contextlib.suppress(OSError):
            os.close(from_chrome[0])
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        err_file.close()
        shutil.rmtree(profile, ignore_errors=True)
    return Run(dom, screenshot if screenshot is not None and screenshot.exists() else None)
