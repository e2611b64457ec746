"""Headless Chromium for the browser tests (not a test module): find it, run it bounded in time, kill what it started
(and :class:`LiveBrowser`, a real-time page the benchmarks read over the DevTools protocol).

Chromium is the Debian package ``chromium`` (``.ci/run`` installs it when it is missing;
``$GCS_TAU_CHROMIUM`` names another binary). Where it cannot be had, or cannot start here,
the tests that need it are skipped with the reason. Every run gets its own profile folder,
its own process group (killed at the end, whatever happened), a virtual time budget (the
page's clock runs as fast as the page can be drawn, so a loaded machine makes it slower,
never wrong) and a wall-clock bound. WebGL (plotly's 3D) is drawn by SwiftShader, on the CPU.
"""

from __future__ import annotations

import contextlib
import functools
import html
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

WALL_LIMITS_S = (120.0, 240.0)
"""The longest each try of one browser run may take (a loaded 2-core machine took 35-48 s for a 5.4 MB page).
Headless Chromium with ``--virtual-time-budget`` now and then never finishes (once in ~35 runs of the
replay page by hand, once in a suite run of 2026-12-25, the page's own clock stopped with nothing
drawn late): a run that hangs is killed and tried once more in a fresh profile; a second hang fails."""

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


def group_cpu_seconds(pgid: int) -> float:
    """CPU time (user + system, s) of the live processes of process group ``pgid`` (Linux ``/proc``; 0 elsewhere)."""
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    total = 0
    for entry in Path("/proc").glob("[0-9]*"):
        with contextlib.suppress(OSError, ValueError, IndexError):
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            if int(fields[2]) == pgid:  # pgrp; utime and stime follow at 11 and 12 (after the state)
                total += int(fields[11]) + int(fields[12])
    return total / tick


class LiveBrowser:
    """Headless Chromium on ``url`` in real time (no virtual time), for the benchmarks: :meth:`evaluate`
    runs JavaScript in the page over the DevTools protocol on a pipe (``--remote-debugging-pipe``:
    NUL-separated JSON on file descriptors 3 and 4, no network port). ``nice``: the browser's
    niceness. :meth:`close` (or the context manager) kills every process it started."""

    def __init__(self, url: str, *, nice: int = 10, size: tuple[int, int] = (1300, 1000)) -> None:
        binary = chromium_binary()
        if binary is None:
            raise RuntimeError(NO_CHROMIUM)
        self.profile = Path(tempfile.mkdtemp(prefix="gcs-tau-chromium-"))
        to_browser, self._w = os.pipe()
        self._r, from_browser = os.pipe()

        def child() -> None:
            os.nice(nice)
            a, b = os.dup(to_browser), os.dup(from_browser)  # dup2 onto 3 and 4 leaves them inheritable
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.proc = subprocess.Popen([binary, *FLAGS, f"--user-data-dir={self.profile}", f"--window-size={size[0]},{size[1]}",
                                      "--remote-debugging-pipe", url], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     start_new_session=True, close_fds=False, preexec_fn=child, cwd=self.profile)
        os.close(to_browser)
        os.close(from_browser)
        self._buf, self._id = b"", 0
        self._session: str | None = None

    def _call(self, method: str, params: dict[str, Any] | None = None, timeout: float = 30.0) -> dict[str, Any]:
        import select
        import time

        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if self._session is not None:
            msg["sessionId"] = self._session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            while b"\0" not in self._buf:
                left = deadline - time.monotonic()
                if left <= 0 or not select.select([self._r], [], [], left)[0]:
                    raise TimeoutError(f"Chromium did not answer {method} in {timeout:g} s")
                chunk = os.read(self._r, 1 << 16)
                if not chunk:
                    raise RuntimeError("Chromium closed its DevTools pipe")
                self._buf += chunk
            line, self._buf = self._buf.split(b"\0", 1)
            answer = json.loads(line)
            if answer.get("id") == self._id:
                return dict(answer)

    def evaluate(self, expression: str) -> Any:
        """The value of ``expression`` in the page (JSON-able), or None when it threw."""
        if self._session is None:
            pages = [t for t in self._call("Target.getTargets")["result"]["targetInfos"] if t["type"] == "page"]
            self._session = self._call("Target.attachToTarget", {"targetId": pages[0]["targetId"], "flatten": True})["result"]["sessionId"]
        got = self._call("Runtime.evaluate", {"expression": expression, "returnByValue": True})
        return None if "exceptionDetails" in got.get("result", {}) else got["result"]["result"].get("value")

    def cpu_seconds(self) -> float:
        """CPU time (user + system, s) used so far by the browser's live processes (its process group;
        Linux ``/proc``): what drawing the page costs, whatever share of the CPU the browser gets."""
        return group_cpu_seconds(self.proc.pid)

    def close(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)
        for fd in (self._r, self._w):
            with contextlib.suppress(OSError):
                os.close(fd)
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> LiveBrowser:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
