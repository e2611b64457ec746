"""``gcs-tau bench flyability``: tracking when flown, methods paired by case, on the calibrated
simulated fleet (``--fleet sim``) or on real ArduCopter 4.6 SITL (``--fleet real``).

Flies every (case, method) (:mod:`gcs_tau.study.flyrun`; finished flights in ``DIR`` are kept, so
an interrupted run is resumed by running it again), then writes ``DIR/FLEET-records.csv`` (one row
per vehicle-flight) and ``DIR/FLEET-summary.md``: the paired tables of :mod:`gcs_tau.study.flown` (tracking) and
:mod:`gcs_tau.study.attitude` (attitude and thrust, when the flights logged them).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import sys
from pathlib import Path

from gcs_tau.commands._values import integer, real

FLEETS: tuple[str, ...] = ("sim", "real")
DEFAULT_METHODS: tuple[str, ...] = ("tau-g", "tau-h", "tau-h-pass")
DEFAULT_CASES = {"sim": 40, "real": 8}


def add_parser(sub: argparse._SubParsersAction, methods_type: object, seed_type: object) -> None:
    """The ``flyability`` suite's arguments (``methods_type``/``seed_type``: ``bench paper``'s)."""
    from gcs_tau.study import scenario

    p = sub.add_parser("flyability", help="tracking when flown: tau-G vs tau-H vs tau-H-pass, paired by case",
                       description=(
                           "Plan each case with each method and fly it: --fleet sim, cases of bench paper on the "
                           "calibrated simulated fleet (at --speedup); --fleet real, ring cases (a slot near the "
                           "ring's centre, passed or stopped at) on three real ArduCopter 4.6 SITL vehicles, in "
                           "real time. Writes FLEET-records.csv and FLEET-summary.md (means with 95 % bootstrap "
                           "intervals, paired differences with Wilcoxon p-values) into DIR; flights already in "
                           "DIR are kept."))
    p.add_argument("--fleet", choices=FLEETS, default="sim", help="sim (default) or real")
    p.add_argument("--cases", type=integer(1), default=None, metavar="N",
                   help=f"cases (default {DEFAULT_CASES['sim']} sim, {DEFAULT_CASES['real']} real)")
    p.add_argument("--first-case", type=integer(0), default=0, metavar="K",
                   help="fly cases K .. K+N-1 (default 0): two runs into one DIR split the cases between them")
    p.add_argument("--uavs", type=integer(1, 10), default=4, metavar="N", help="sim: vehicles per case (default 4)")
    p.add_argument("--scenario", choices=scenario.LAYOUTS, default="slots", help="sim: bench paper's family (default slots)")
    p.add_argument("--methods", type=methods_type, default=DEFAULT_METHODS, metavar="M,M",
                   help=f"comma-separated methods (default {','.join(DEFAULT_METHODS)})")
    p.add_argument("--seed", type=seed_type, default=1, metavar="N", help="campaign seed (default 1)")
    p.add_argument("--speedup", type=real(0.5, 20.0), default=4.0, metavar="X",
                   help="sim: the simulated fleet's speedup (default 4)")
    p.add_argument("--iterations", type=integer(1), default=150, metavar="I", help="sim: IterMax (default 150)")
    p.add_argument("--particles", type=integer(2), default=40, metavar="P", help="sim: PSO swarm size (default 40)")
    p.add_argument("--workers", type=integer(1), default=1, metavar="W", help="sim: planning processes (default 1)")
    p.add_argument("-o", "--output", type=Path, default=Path("bench-flyability"), metavar="DIR",
                   help="output folder (default ./bench-flyability)")
    p.add_argument("--report-only", action="store_true", help="fly nothing: tabulate the flights already in DIR")


def records_csv(records: list[dict[str, object]]) -> str:
    """The records as CSV text (the union of their keys, in first-seen order; blank where absent)."""
    keys: dict[str, None] = {}
    for r in records:
        keys.update(dict.fromkeys(r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(keys), restval="", lineterminator="\n")
    w.writeheader()
    w.writerows(records)
    return buf.getvalue()


def run(args: argparse.Namespace) -> int:
    from gcs_tau.core.fileio import atomic_write_text, check_output_dir
    from gcs_tau.study import flown, flyrun
    from gcs_tau.study.attitude import ATTITUDE_FIGURES, ATTITUDE_LABELS

    out: Path = check_output_dir(args.output, "-o")
    n = args.cases if args.cases is not None else DEFAULT_CASES[args.fleet]
    cases = range(args.first_case, args.first_case + n)
    say = lambda s: print(s, file=sys.stderr, flush=True)
    if not args.report_only:
        out.mkdir(parents=True, exist_ok=True)
        if args.fleet == "sim":
            flyrun.fly_sim_cases(out, cases, args.methods, n_uav=args.uavs, seed=args.seed, layout=args.scenario,
                                 speedup=args.speedup, iterations=args.iterations, particles=args.particles,
                                 workers=args.workers, say=say)
        else:
            from gcs_tau.sitl.stacks import missing_reason, sitl_dir

            why = missing_reason(sitl_dir(Path(__file__).resolve().parents[2]), ("arducopter",))
            if why:
                print(f"--fleet real: {why}", file=sys.stderr)
                return 2
            flyrun.fly_real_cases(out, cases, args.methods, seed=args.seed, say=say)
    ids = [flyrun.sim_case_id(c, b) for c in cases for b in (False, True)] if args.fleet == "sim" else list(cases)
    recs = flyrun.flight_records(out, args.fleet, ids, args.methods)
    if not recs:
        print(f"{out}: no flights of --fleet {args.fleet} there", file=sys.stderr)
        return 2
    kept, starved = flown.usable(recs)
    tab = flown.paired_table(kept, args.methods)
    not_flown = sorted({(r["case"], r["method"], r["status"]) for r in recs if r["status"] != "completed"})
    by_vehicle = flown.paired_table(kept, args.methods, unit="vehicle")
    lines = [f"# Flyability flown, --fleet {args.fleet}", "", "Paired by case (a case's vehicles averaged):", "",
             flown.table_markdown(tab), "", "Paired by vehicle-flight (the same vehicle of the same case; the vehicles "
             "of one flight are not independent):", "", flown.table_markdown(by_vehicle), ""]
    if any(float(r.get("attitude_samples") or 0.0) > 0 for r in kept):  # flights that logged them
        lines += [f"Attitude and thrust (ATTITUDE, VFR_HUD and ATTITUDE_TARGET at {flyrun.ATTITUDE_HZ:g} Hz, from the tlogs), "
                  "paired by case:", "",
                  flown.table_markdown(flown.paired_table(kept, args.methods, ATTITUDE_FIGURES), 2, ATTITUDE_LABELS), "",
                  "Paired by vehicle-flight:", "",
                  flown.table_markdown(flown.paired_table(kept, args.methods, ATTITUDE_FIGURES, unit="vehicle"), 2,
                                       ATTITUDE_LABELS), ""]
    hashes = sorted({(r["case"], r["method"], r["plan_sha256"]) for r in recs if r.get("plan_sha256")})
    if hashes:  # --fleet real: the plans are the same on every rerun of the command (gcs_tau.study.ringplan)
        digest = hashlib.sha256("".join(f"{c} {m} {h}\n" for c, m, h in hashes).encode()).hexdigest()
        sides = sorted({(r["case"], r["method"], r["side"]) for r in recs if r.get("side")})
        turned = sum(1 for *_, side in sides if side == "turned")
        lines += [f"Plans: {len(hashes)}, made from the nominal ring points; sha256 of their list (case, method, "
                  f"plan_sha256 per line): {digest}; flown from the ring side {len(sides) - turned}, turned {turned}", ""]
    again = sorted({(r["case"], r["method"], r["first_status"]) for r in recs if r.get("attempts", 1) > 1})
    if again:
        lines += ["Flown again (the second flight counts): " + "; ".join(f"case {c} {m}: first {s}" for c, m, s in again), ""]
    if not_flown:
        lines += ["Not completed: " + "; ".join(f"case {c} {m}: {s}" for c, m, s in not_flown), ""]
    if starved:
        lines += [f"Left out, a report gap above {flown.MAX_TRACK_GAP:g} s (starved of CPU): "
                  + "; ".join(f"case {c} {m}" for c, m in starved), ""]
    atomic_write_text(out / f"{args.fleet}-records.csv", records_csv(recs))
    atomic_write_text(out / f"{args.fleet}-summary.md", "\n".join(lines))
    print("\n".join(lines))
    return 0
