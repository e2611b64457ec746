"""Figure: the same crossing streamed and played on board, each vehicle's tracking error over the mission.

Reads two flight logs of one mission (``fly --log``: ``plan.json``, ``track/<id>.csv``, ``summary.json``),
e.g. those of ``sitl_tests/test_real_onboard.py``'s crossing (real ArduCopter 4.6 SITL; its temporary
folder ``.../test_the_crossing_flown_on_boa0/{stream,onboard}/log``), and draws per vehicle the distance
(m) from its reported position to where its plan is at that mission time (``flight.monitor.tracking_errors``,
the monitor's measure), streamed dashed, on board solid, RMS in the legend::

    .venv/bin/python benchmarks/figure_onboard_tracking.py STREAM_LOG ONBOARD_LOG -o docs/img/onboard-vs-streamed.png
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from gcs_tau.flight.log import read_track
from gcs_tau.flight.monitor import tracking_errors
from gcs_tau.planning.planfile import load_plan


def errors(log: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per vehicle (mission s, tracking error m) over the mission ``[0, arrival time]`` of the log."""
    plan = load_plan(log / "plan.json")
    arrival = float(json.loads((log / "summary.json").read_text())["arrival_time"])
    out = {}
    for vid, traj in sorted(plan.trajectories.items()):
        tr = read_track(log / "track" / f"{vid}.csv")
        sel = (tr.t >= 0.0) & (tr.t <= arrival)
        out[vid] = (tr.t[sel], tracking_errors(tr.t[sel], tr.pos[sel], traj))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("stream", type=Path, help="log of the crossing streamed")
    ap.add_argument("onboard", type=Path, help="log of the same crossing played on board")
    ap.add_argument("-o", "--out", type=Path, required=True, help="PNG to write")
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gcs_tau.plot.style import vehicle_colors

    streamed, onboard = errors(args.stream), errors(args.onboard)
    if sorted(streamed) != sorted(onboard):
        print(f"the two logs fly different vehicles: {sorted(streamed)} vs {sorted(onboard)}", file=sys.stderr)
        return 2
    fig, ax = plt.subplots(figsize=(8, 4))
    for vid, color in zip(sorted(streamed), vehicle_colors(len(streamed)), strict=True):
        for (t, e), style, how in ((streamed[vid], "--", "streamed"), (onboard[vid], "-", "on board")):
            ax.plot(t, e, style, color=color, label=f"{vid} {how}: RMS {np.sqrt(np.mean(e ** 2)):.3f} m")
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("tracking error (m)")
    ax.set_title("the same crossing streamed (dashed) and played on board (solid)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=args.out.parent)
    os.close(fd)
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
