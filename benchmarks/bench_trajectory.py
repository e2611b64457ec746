"""Benchmark: evaluating trajectory states, lengths and peaks.

Run: ``python benchmarks/bench_trajectory.py`` (prints its figures; not part of the tests).
"""

from __future__ import annotations

import time

import numpy as np

from gcs_tau.core import tau
from gcs_tau.core.trajectory import Trajectory


def best_of(fn, repeat: int = 7) -> float:
    """Best wall time of ``repeat`` calls (s)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    n = 10**6
    t = np.linspace(0.0, 42.0, n)
    for law in tau.LAWS:
        k1 = [0.45, 0.3, 0.4] if law != "tau-h" else [0.5, 0.7, 0.9]
        k2 = [0.35, 0.25, 0.45] if law != "tau-h" else [0.3, 0.6, 0.8]
        tr = Trajectory.from_points(law, [[0, 0, 10], [15, 14, 15], [25, 28, 12]], [2, 20, 40], [k1, k2])
        one = Trajectory(tr.segments[:1])
        dt2 = best_of(lambda tr=tr: tr.state(t))
        dt1 = best_of(lambda one=one: one.state(t))
        print(f"{law}: 10^6 states (p, v, a): 1 segment {dt1 * 1e3:6.1f} ms, 2 segments {dt2 * 1e3:6.1f} ms")
    d = np.random.default_rng(0).uniform(-20, 20, (10000, 3))
    k = np.random.default_rng(1).uniform(0.05, 1.0, (10000, 3))
    dt = best_of(lambda: tau.path_length(d, k), 3)
    print(f"path_length: 10^4 segments in {dt * 1e3:.1f} ms ({dt / 1e4 * 1e6:.2f} us/segment)")
    tr = Trajectory.from_points("tau-h", [[0, 0, 10], [25, 28, 12]], [0, 40], [[0.5, 0.7, 0.9]])
    dt = best_of(lambda: tr.segments[0].length(), 5)
    print(f"Segment.length (adaptive quadrature): {dt * 1e3:.2f} ms")
    kk = np.random.default_rng(2).uniform(0.05, 1.0, 200)
    t0 = time.perf_counter()
    tau.peak_factors("tau-h", kk)
    print(f"peak_factors (exact): {(time.perf_counter() - t0) / kk.size * 1e3:.2f} ms per k")
    dt = best_of(lambda: tau.peak_factors_sampled("tau-h", k), 3)
    print(f"peak_factors_sampled: 3x10^4 k in {dt * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
