"""``gcs-tau bench paper``: reproduce section 5 of the tau-H-PSO paper (Table 1, Figs. 10-12).

The command line of the study only: the study itself is :mod:`gcs_tau.study` (scenario,
job, campaign, records, report) and its figures :mod:`gcs_tau.plot.study`. (The scripts
in ``benchmarks/`` are timing measurements of the code, not this study.)
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs_tau.commands._values import SEED, integer, real
from gcs_tau.core.errors import InputError, quoted
from gcs_tau.core.fileio import check_output_dir
from gcs_tau.core.jsonfile import read_json_file
from gcs_tau.core.limits import MAX_SUMMARY_BYTES

if TYPE_CHECKING:  # the study (pydantic missions, scipy) is imported by this command only, in its functions
    from gcs_tau.study import campaign, report
    from gcs_tau.study.job import Record

NAME = "bench"
HELP = "benchmark campaigns: `bench paper` reproduces the paper's simulation study (section 5), `bench flyability` flies its plans"


def _uavs(text: str) -> tuple[int, ...]:
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                out.extend(range(a, b + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected fleet sizes like 2-10 or 2,5,10, got {text!r}") from None
    if not out or min(out) < 2:
        raise argparse.ArgumentTypeError(f"fleet sizes must be >= 2, got {text!r}")
    return tuple(sorted(set(out)))


def _choices(allowed: tuple[str, ...], what: str) -> Callable[[str], tuple[str, ...]]:
    def parse(text: str) -> tuple[str, ...]:
        names = tuple(dict.fromkeys(x.strip() for x in text.split(",") if x.strip()))
        bad = [n for n in names if n not in allowed]
        if bad or not names:
            raise argparse.ArgumentTypeError(f"unknown {what} {', '.join(bad) or text!r}; expected some of {', '.join(allowed)}")
        return names

    parse.__name__ = what
    return parse


def _reals(low: float, high: float | None = None) -> Callable[[str], tuple[float, ...]]:
    """argparse type: comma-separated finite numbers in ``[low, high]``, in the order given, no repeats."""
    one = real(low, high)

    def parse(text: str) -> tuple[float, ...]:
        vals = tuple(dict.fromkeys(one(x.strip()) for x in text.split(",") if x.strip()))
        if not vals:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
        return vals

    parse.__name__ = "numbers"
    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from gcs_tau.study import campaign, scenario
    from gcs_tau.study.job import ARRIVALS, EXPERIMENTS

    sub = parser.add_subparsers(dest="suite", metavar="SUITE", required=True)
    p = sub.add_parser("paper", help="the paper's study: OAAT-PSO, tau-G-PSO, tau-H-PSO on random 2-10 UAV cases",
                       description=(
                           "Reproduce section 5 of the tau-H-PSO paper: random cases of 2-10 UAVs in a 30 m cube "
                           "(vmax 5 m/s, amax 2 m/s^2, PAZ radius 1.5 m, safe distance 1 m, start -> slot near a "
                           "middle point -> goal, common arrival). Writes cases.csv, histories.csv, Table 1, "
                           "Figs. 10, 11, 12a-d and summary.md into DIR. Runs on every core by default."))
    d = campaign.CampaignConfig()
    p.add_argument("--cases", type=integer(1), default=d.cases, metavar="N",
                   help=f"test cases per fleet size (paper: 100; default {d.cases})")
    p.add_argument("--uavs", type=_uavs, default=d.uavs, metavar="A-B",
                   help="fleet sizes, e.g. 2-10 or 2,5,10 (default 2-10)")
    p.add_argument("--methods", "--strategies", dest="methods", type=_choices(scenario.METHODS, "methods"),
                   default=d.methods, metavar="M,M",
                   help=f"comma-separated methods: the planner strategies, and {scenario.PASS_METHOD} (tau-H flying "
                        f"through the slots, not stopping; beyond the paper); default {','.join(d.methods)}")
    p.add_argument("--experiments", type=_choices(EXPERIMENTS, "experiments"), default=d.experiments,
                   metavar="E,E", help="convergence (Table 1, Figs. 10-11), whole (Fig. 12) and/or arrival (the "
                                       "shortest verified arrival time, by arrival_time: auto; beyond the paper); "
                                       "default convergence,whole")
    p.add_argument("--iterations", type=integer(1), default=d.iterations, metavar="I",
                   help=f"IterMax of the whole method (paper: 150; default {d.iterations})")
    p.add_argument("--convergence-iterations", type=integer(1), default=d.convergence_iterations,
                   metavar="I", help=f"global iterations of the convergence experiment (paper: 100; default "
                                     f"{d.convergence_iterations})")
    p.add_argument("--particles", type=integer(2), default=d.particles, metavar="P",
                   help=f"PSO swarm size (default {d.particles})")
    p.add_argument("--seed", type=SEED, default=d.seed, metavar="N",
                   help=f"campaign seed: the same seed gives the same cases and results (default {d.seed})")
    p.add_argument("--spacing", type=real(0.1), default=d.spacing, metavar="M",
                   help=f"minimum distance between starts, goals and slots, m (default {d.spacing:g})")
    p.add_argument("--time-slack", "--slack", dest="time_slacks", type=_reals(1.0, 100.0), default=d.time_slacks,
                   metavar="X[,X]", help="arrival time / fastest straight-leg flight of the slowest vehicle (with "
                                         "--arrival per-law: / the method's own shortest verified arrival time); "
                                         "several values sweep it (the solve-rate curve); default "
                                         f"{d.time_slacks[0]:g}")
    p.add_argument("--scenario", choices=scenario.LAYOUTS, default=d.layout,
                   help="slots: a slot per vehicle around the middle point (default); common-middle: every vehicle "
                        "passes the middle point itself, one after another in an order the timing chooses")
    p.add_argument("--arrival", choices=ARRIVALS, default=d.arrival,
                   help="shared: every method gets the case's arrival time (default, the paper); per-law: each "
                        "method its own shortest verified arrival time (arrival_time: auto) times --slack")
    p.add_argument("--k-low", dest="k_lows", type=_reals(0.001, 0.5), default=d.k_lows, metavar="K[,K]",
                   help=f"the planner's coupling floor, smallest k searched; several values sweep it "
                        f"(default {d.k_lows[0]:g})")
    p.add_argument("--seeds", type=integer(1, 100), default=d.seeds, metavar="K",
                   help="PSO seeds per case (default 1): the report splits the variance into within-case "
                        "(optimiser) and between-case parts")
    p.add_argument("--seed-particle", action="store_true",
                   help="start every swarm with gcs-tau's straight-line particle (the planner's default); "
                        "without it every particle is random, as the paper's Algorithm 1")
    p.add_argument("-o", "--output", type=Path, default=Path("bench-paper"), metavar="DIR",
                   help="output folder (default ./bench-paper)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=integer(1), default=None, metavar="W",
                   help=f"local worker processes (default: every core, here {campaign.default_workers()})")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask distributed cluster, e.g. tcp://10.0.0.5:8786 "
                        "(needs the 'dask' extra); same results as the local pool for the same seed")
    p.add_argument("--resume", action="store_true",
                   help="keep the results of DIR/records.jsonl from an interrupted run of the same campaign "
                        "and run only the missing plannings")
    p.add_argument("--report-only", action="store_true",
                   help="plan nothing: rebuild Table 1, the figures and summary.md in DIR from its cases.csv, "
                        "histories.csv and campaign.json")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from gcs_tau.commands import _flyability

    _flyability.add_parser(sub, _choices(scenario.METHODS, "methods"), SEED)


def write_outputs(out: Path, recs: Sequence[Record], cfg: dict[str, Any], run_info: dict[str, Any]) -> report.Report:
    """Everything of a campaign folder but ``records.jsonl``: the raw CSVs, summary.md, campaign.json, the figures."""
    from gcs_tau.plot.study import write_figures
    from gcs_tau.study import report

    rep = report.write_report(out, recs, cfg, run_info)
    write_figures(out, rep.agg, rep.inf, rep.sweeps)
    return rep


def _report_only(out: Path) -> int:
    from gcs_tau.study import records, report

    recs = records.read_records(out)
    _, meta = read_json_file(out / "campaign.json", "campaign", MAX_SUMMARY_BYTES)
    try:
        cfg, run_info = dict(meta["config"]), dict(meta["run"])
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(f"{out}/campaign.json: not a campaign record ({type(err).__name__}: {quoted(str(err))})") from None
    rep = write_outputs(out, recs, cfg, run_info)
    print(f"rebuilt {out}/summary.md and the figures from {len(recs)} records")
    print(report.table1_markdown(rep.agg, rep.inf))
    return 0


def command_line(cfg: campaign.CampaignConfig, out: Path, scheduler: str | None) -> str:
    """The ``gcs-tau bench paper`` command that runs campaign ``cfg`` (every option explicit)."""
    from gcs_tau.study.job import K_LOW_DEFAULT

    uavs = cfg.uavs
    contiguous = list(uavs) == list(range(uavs[0], uavs[-1] + 1))
    parts = ["gcs-tau", "bench", "paper", "--cases", str(cfg.cases),
             "--uavs", f"{uavs[0]}-{uavs[-1]}" if contiguous and len(uavs) > 1 else ",".join(map(str, uavs)),
             "--methods", ",".join(cfg.methods), "--experiments", ",".join(cfg.experiments),
             "--iterations", str(cfg.iterations), "--convergence-iterations", str(cfg.convergence_iterations),
             "--particles", str(cfg.particles), "--seed", str(cfg.seed),
             "--spacing", f"{cfg.spacing:g}", "--time-slack", ",".join(f"{x:g}" for x in cfg.time_slacks)]
    if cfg.layout != "slots":
        parts += ["--scenario", cfg.layout]
    if cfg.arrival != "shared":
        parts += ["--arrival", cfg.arrival]
    if cfg.k_lows != (K_LOW_DEFAULT,):
        parts += ["--k-low", ",".join(f"{x:g}" for x in cfg.k_lows)]
    if cfg.seeds != 1:
        parts += ["--seeds", str(cfg.seeds)]
    if cfg.seed_particle:
        parts.append("--seed-particle")
    if scheduler:
        parts += ["--scheduler", scheduler]
    parts += ["-o", str(out)]
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    from gcs_tau.study import campaign, report, scenario

    if args.suite == "flyability":
        from gcs_tau.commands import _flyability

        return _flyability.run(args)
    if args.suite != "paper":  # pragma: no cover - argparse enforces the choice
        raise InputError(f"unknown suite {args.suite!r}")
    cfg = campaign.CampaignConfig(
        cases=args.cases, uavs=args.uavs, methods=args.methods, iterations=args.iterations,
        convergence_iterations=args.convergence_iterations, particles=args.particles, seed=args.seed,
        experiments=args.experiments, spacing=args.spacing, time_slacks=args.time_slacks,
        seed_particle=args.seed_particle, seeds=args.seeds, layout=args.scenario, arrival=args.arrival,
        k_lows=args.k_lows,
    )
    out: Path = check_output_dir(args.output, "-o")
    if args.report_only:
        return _report_only(out)
    # every case must be constructible before any work is sent out
    try:
        scenario.make_case(max(cfg.uavs), 0, cfg.seed, cfg.scenario)
    except (RuntimeError, ValueError) as err:
        raise InputError(f"--spacing/--uavs: cannot make a case: {err}") from None
    jobs = campaign.make_jobs(cfg)
    out.mkdir(parents=True, exist_ok=True)
    rec_path = out / "records.jsonl"
    kept = campaign.load_partial(rec_path, jobs) if args.resume else {}
    todo = [j for j in jobs if j.id not in kept]
    workers = None if args.scheduler else (args.workers or campaign.default_workers())
    where = f"Dask cluster {args.scheduler}" if args.scheduler else f"{workers} local worker process(es)"
    sweeps = "".join(f" x {n} {what}" for n, what in ((cfg.seeds, "seeds"), (len(cfg.time_slacks), "slacks"),
                                                       (len(cfg.k_lows), "k_low values")) if n > 1)
    print(f"gcs-tau bench paper: {len(jobs)} plannings ({cfg.cases} cases x {len(cfg.uavs)} fleet sizes x "
          f"{len(cfg.methods)} methods x {len(cfg.experiments)} experiments{sweeps}) on {where}"
          + (f"; {len(kept)} kept from {rec_path}" if kept else ""), file=sys.stderr)
    from tqdm import tqdm

    bar = tqdm(total=len(jobs), initial=len(kept), unit="plan", desc="bench paper", disable=args.no_progress,
               file=sys.stderr, dynamic_ncols=True, smoothing=0.02)
    failed = 0
    t0 = time.perf_counter()
    # every finished planning is appended at once: an interrupted campaign can be resumed
    with open(rec_path, "a" if args.resume else "w", encoding="utf-8") as log:

        def on_done(rec: Record) -> None:
            nonlocal failed
            failed += bool(rec.get("error"))
            log.write(json.dumps(rec) + "\n")
            log.flush()
            bar.set_postfix_str(f"{rec['experiment']} {rec['strategy']} n={rec['n_uav']}"
                                + (f" failed={failed}" if failed else ""))
            bar.update(1)

        try:
            recs = list(kept.values()) + campaign.run_jobs(todo, workers=workers, scheduler=args.scheduler,
                                                           on_done=on_done)
        finally:
            bar.close()
    wall = time.perf_counter() - t0
    plannings_per_min = len(todo) / wall * 60.0 if wall > 0 else float("nan")
    run_info = {
        "command": command_line(cfg, out, args.scheduler),
        "executor": where,
        "wall_time_s": round(wall, 1),
        "plannings": len(jobs),
        "plannings_run_now": len(todo),
        "plannings_per_minute": round(plannings_per_min, 1),
        "cases_per_minute": round(len(todo) / len(jobs) * cfg.cases * len(cfg.uavs) / wall * 60.0, 2)
        if wall > 0 else None,
        "failed_jobs": failed,
        "gcs_tau_version": __import__("gcs_tau").__version__,
    }
    rep = write_outputs(out, recs, campaign.config_dict(cfg), run_info)
    agg = rep.agg
    print(f"wrote {out}/summary.md, cases.csv, histories.csv and the figures "
          f"({wall:.1f} s, {plannings_per_min:.1f} plannings/min)", file=sys.stdout)
    if agg.table1 and any(agg.table1.values()):
        print("Table 1 (global PSO iterations until the mean normalised cost dropped by 90 %):")
        print(report.table1_markdown(agg, rep.inf))
    return 1 if failed else 0
