"""How often the fleet view's page really updates: headless Chromium on ``gcs-tau view``'s page, in real time.

Serves ``LOGDIR`` (a flight log, e.g. from ``gcs-tau fly missions/paper-5uav.yaml --sim --yes
--log LOGDIR``) with the view's own server, opens the page in headless Chromium (no virtual
time: the wall clock) for ``--seconds``, counts the snapshots the server was asked for and prints
the rate after the first 5 s, and the time a snapshot took. While the page polled ``/state.json``
(the next request once the last answer was drawn) that rate was the page's updates per second;
since the page reads the pushed event stream (``/events``, :mod:`gcs_tau.view.stream`) it is the
stream's looks at the source (10/s whatever the page draws): the page's own count of what it drew
is ``updates`` in its ``#view-drawn`` (the browser tests read it, ``sitl_tests/chromium.py``'s ``run_live``).

    .venv/bin/python benchmarks/bench_view_rate.py LOGDIR [--seconds 30] [--nice 10]
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "sitl_tests"))
from chromium import FLAGS, chromium_binary  # the browser tests' flags, from sitl_tests/

from gcs_tau.view.replay import LogReplay, ReplaySource
from gcs_tau.view.server import ViewServer


class Counting:
    """A ViewState that records when each snapshot was asked for and how long it took."""

    def __init__(self, source: ReplaySource) -> None:
        self.source, self.asked, self.took = source, [], []

    def layout(self) -> dict[str, Any]:
        return self.source.layout()

    def snapshot(self) -> dict[str, Any]:
        t0 = time.monotonic()
        out = self.source.snapshot()
        self.asked.append(t0)
        self.took.append(time.monotonic() - t0)
        return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logdir")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--nice", type=int, default=10, help="niceness of the browser (the tests run it at 10)")
    args = ap.parse_args()
    binary = chromium_binary()
    if binary is None:
        print("no Chromium: install the Debian package chromium")
        return 1
    src = Counting(ReplaySource(LogReplay(args.logdir), speed=0.5))
    profile = tempfile.mkdtemp(prefix="gcs-tau-bench-view-")
    with ViewServer(src, "127.0.0.1", 0) as server:
        proc = subprocess.Popen([binary, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0", server.url],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                                preexec_fn=lambda: os.nice(args.nice))
        try:
            time.sleep(args.seconds)
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
            shutil.rmtree(profile, ignore_errors=True)
    t = np.asarray(src.asked)
    w = t[t >= t[0] + 5.0] if t.size else t
    if w.size < 3:
        print(f"only {t.size} snapshots asked for in {args.seconds:g} s")
        return 1
    rate = (w.size - 1) / (w[-1] - w[0])
    took = np.asarray(src.took) * 1e3
    print(f"{t.size} snapshots asked for; after the first 5 s: {rate:.1f}/s over {w[-1] - w[0]:.1f} s "
          f"(browser at nice {args.nice}); snapshot p50 {np.percentile(took, 50):.2f} ms, max {took.max():.2f} ms; "
          f"load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
