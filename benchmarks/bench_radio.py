"""Benchmark: a mission flown by the simulated fleet on one shared port through one simulated radio.

Flies MISSION (default the paper's 5 vehicles) ``--repeats`` times with ``fly --sim --sim-shared-port
--sim-radio BAUD`` at the default flight settings (plus ``--fly-args``), one flight after the other, and
prints one row per flight: status, RMS and max tracking error, arrival spread, the radio's bytes up /
down, its drops and losses, and its queue delay (p50 / p99 up, p99 down, peak; sim s), then the
machine's load average (a starved simulator aborts flights: see docs/benchmarks.md).

    .venv/bin/python benchmarks/bench_radio.py --baud 57600 --repeats 3 --speedup 2
"""

from __future__ import annotations

import argparse
import os
import shlex
import tempfile
from pathlib import Path
from typing import Any

from gcs_tau.cli import main
from gcs_tau.flight.log import read_summary

ROOT = Path(__file__).resolve().parents[1]


def fly_once(mission: Path, baud: int, speedup: float, extra: list[str], log: Path) -> dict[str, Any]:
    """One flight's summary (its log in ``log``)."""
    main(["fly", str(mission), "--sim", "--sim-shared-port", "--sim-radio", str(baud), "--speedup", f"{speedup:g}",
          *extra, "--yes", "--log", str(log)])
    return read_summary(log)


def row(s: dict[str, Any]) -> str:
    """A markdown table row of one flight's summary."""
    v = s.get("vehicles") or {}
    rms = [x["rms_tracking_error"] for x in v.values() if x.get("rms_tracking_error") is not None]
    peak = [x["peak_tracking_error"] for x in v.values() if x.get("peak_tracking_error") is not None]
    radios = (s.get("sim") or {}).get("radio") or {}
    if not radios:
        return f"| {s['status']} | {s.get('reason') or ''} |"
    (r,) = radios.values()
    up, down = r["up"], r["down"]
    rng = (lambda xs: f"{min(xs):.3f}-{max(xs):.3f} m" if xs else "-")
    spread = s.get("arrival_spread")
    return (f"| {s['status']} | {rng(rms)} | {rng(peak)} | {'-' if spread is None else f'{spread:.3f} s'} | "
            f"{up['bytes']} / {down['bytes']} | {up['dropped']} / {down['dropped']} (lost {up['lost']} / {down['lost']}) | "
            f"{up['queue_p50_s']:.3f} / {up['queue_p99_s']:.3f} s, {down['queue_p99_s']:.3f} s, {r['peak_queue_s']:.3f} s |")


def run() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mission", type=Path, default=ROOT / "missions" / "paper-5uav.yaml")
    p.add_argument("--baud", type=int, default=57600)
    p.add_argument("--speedup", type=float, default=2.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--fly-args", default="", help="more fly options, one string (e.g. '--rate 5')")
    args = p.parse_args()
    print("| status | RMS tracking | max tracking | arrival spread | radio up / down (B) | drops up / down | queue p50 / p99 up, p99 down, peak |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="bench-radio-") as tmp:
        for k in range(args.repeats):
            s = fly_once(args.mission, args.baud, args.speedup, shlex.split(args.fly_args), Path(tmp) / f"flight-{k}")
            print(row(s), flush=True)
    print(f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run())
