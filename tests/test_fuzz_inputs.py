"""Fuzz: mutated missions, plans, fleet files, flight summaries and command lines, from a fixed seed.

Every case runs the real command in-process and must end as a user may expect: exit 0, 1
(refused/failed, with its reason) or 2 (bad input: one ``error:`` line of bounded length),
never a traceback (any exception other than argparse's exit fails the case), never a file
outside the case's folder, and within the per-test timeout (a hang fails). The mutations
cover each class of issue 11 (non-finite numbers, huge integers, deep nesting, non-UTF-8,
anchor bombs, huge values, wrong types, missing/unknown/duplicate keys, empty lists, hostile
ids and names, bad output paths, malformed summaries, bad option values) and combine them at
random, including the planner's own edges (a zero-length leg, a via point equal to the start,
arrival_time 1e308, a coupling coefficient near 0, a 10-day segment), and the fields of issue 13
(plan version 2: ``version``, a vehicle's ``via_mode``, overlapping legs; missions: ``via_mode``,
``via_tolerance``, ``arrival_time: auto``, ``arrival_slack``).
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import random
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from planhelp import parallel_plan

from gcs_tau.cli import main
from gcs_tau.core.errors import InputError
from gcs_tau.flight.fleetfile import load_fleet
from gcs_tau.planning.planfile import plan_to_dict, sha256_of

SEED = int(os.environ.get("GCS_TAU_FUZZ_SEED", "20260111"))
"""Fixed, so the suite is the same every run; set ``GCS_TAU_FUZZ_SEED`` to explore other cases."""
ROOT = Path(__file__).resolve().parents[1]

HOSTILE_TEXT = ["NaN", "Infinity", "-Infinity", "1e400", "-1e400", "1" * 5000, "[" * 3000 + "]" * 3000, "\"\\ud800\"", "nul"]
"""JSON value texts Python's json accepts or chokes on, that a plan file must refuse."""


def hostile_values(rng: random.Random) -> Any:
    """A value to put where a valid one was."""
    pool: list[Callable[[], Any]] = [
        lambda: None, lambda: True, lambda: "", lambda: "x", lambda: [], lambda: {}, lambda: -1, lambda: 0, lambda: 2**70,
        lambda: 1e308, lambda: -1e308, lambda: "../../../pwned", lambda: "a/b", lambda: ".", lambda: "\x00",
        lambda: "é" * rng.randint(1, 300), lambda: "n" * rng.choice([10, 1000, 100_000]), lambda: [0.0] * rng.choice([0, 2, 4, 10_000]),
        lambda: [[[[]]]], lambda: {"a": 1}, lambda: rng.uniform(-1e3, 1e3), lambda: rng.randint(-10**3, 10**3), lambda: [1, "a", None],
    ]
    return rng.choice(pool)()


def paths(doc: Any, prefix: tuple = ()) -> Iterator[tuple]:
    """Every path (keys/indices) to a value of ``doc``, the root excluded."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield (*prefix, k)
            yield from paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:6]):
            yield (*prefix, i)
            yield from paths(v, (*prefix, i))


def mutate(doc: Any, rng: random.Random) -> Any:
    """One to three random structural mutations of a copy of ``doc``."""
    doc = copy.deepcopy(doc)
    for _ in range(rng.randint(1, 3)):
        found = list(paths(doc))
        if not found:
            break
        where = rng.choice(found)
        parent = doc
        for k in where[:-1]:
            parent = parent[k]
        key = where[-1]
        op = rng.random()
        if op < 0.55:
            parent[key] = hostile_values(rng)
        elif op < 0.7 and isinstance(parent, dict):
            del parent[key]
        elif op < 0.8 and isinstance(parent, dict):
            parent[rng.choice(["extra", "speed", "Name", "id", ""])] = hostile_values(rng)
        elif op < 0.9 and isinstance(parent[key], list):
            parent[key] = [] if rng.random() < 0.5 else parent[key] * rng.choice([2, 50])
        else:
            parent[key] = copy.deepcopy(doc) if rng.random() < 0.3 else {"nested": [parent[key]]}
    return doc


def mutate_text(text: str, rng: random.Random) -> bytes:
    """A text-level mutation: truncated, bytes inserted, a value replaced by a hostile literal, a duplicated line."""
    raw = text.encode("utf-8")
    op = rng.random()
    at = rng.randrange(len(raw))
    if op < 0.2:
        return raw[:at]
    if op < 0.4:
        return raw[:at] + rng.choice([b"\xff", b"\xfe\xfe", b"\x00", b"\xc3", b"\xe2\x82"]) + raw[at:]
    if op < 0.7:
        digits = [i for i, c in enumerate(text) if c.isdigit()]
        i = rng.choice(digits)
        j = i
        while j < len(text) and (text[j].isdigit() or text[j] in ".e-"):
            j += 1
        return (text[:i] + rng.choice(HOSTILE_TEXT) + text[j:]).encode("utf-8", "surrogatepass")
    lines = text.splitlines(keepends=True)
    k = rng.randrange(len(lines))
    return "".join([*lines[:k + 1], lines[k], *lines[k + 1:]]).encode()


def rehash(doc: dict) -> dict:
    """The plan document with hashes that match its (mutated) content, when it still has the fields."""
    if isinstance(doc, dict):
        if "mission" in doc:
            with contextlib.suppress(TypeError, ValueError):
                doc["mission_sha256"] = sha256_of(doc["mission"])
        body = {k: v for k, v in doc.items() if k != "plan_sha256"}
        with contextlib.suppress(TypeError, ValueError):
            doc["plan_sha256"] = sha256_of(body)
    return doc


class Runner:
    """Runs ``gcs-tau`` in-process in a case folder and checks how it ended."""

    def __init__(self, tmp: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
        self.tmp = tmp
        self.capsys = capsys
        self.outside = set(tmp.parent.iterdir())
        monkeypatch.chdir(tmp)
        self.cases = 0
        self.codes: dict[int, int] = {}

    def __call__(self, args: list[str], what: str, allowed: tuple[int, ...] = (0, 1, 2)) -> int:
        try:
            code = main(args)
        except SystemExit as done:  # argparse: usage and the error
            code = done.code if isinstance(done.code, int) else -1
        except BaseException as err:  # a traceback the user would see
            raise AssertionError(f"{what}: gcs-tau {' '.join(a[:60] for a in args)} raised {type(err).__name__}: {str(err)[:300]}") from err
        err = self.capsys.readouterr().err
        assert code in allowed, f"{what}: exit {code} for {args}: {err[-500:]}"
        if code == 2:
            lines = [x for x in err.splitlines() if "error:" in x]
            assert lines, f"{what}: exit 2 without an error line: {err[-300:]}"
            assert len(err) < 20_000, f"{what}: an error message of {len(err)} characters (echoed input?)"
        self.cases += 1
        self.codes[code] = self.codes.get(code, 0) + 1
        return code

    def check_nothing_escaped(self) -> None:
        assert set(self.tmp.parent.iterdir()) == self.outside, "a file was written outside the case folder"


@pytest.fixture
def runner(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> Iterator[Runner]:
    (tmp_path / "case").mkdir()
    r = Runner(tmp_path / "case", capsys, monkeypatch)
    yield r
    r.check_nothing_escaped()


def plan_commands(runner: Runner, p: Path, what: str, *, plot: bool, edited: bool) -> None:
    """Every command that reads plan file ``p`` (outputs beside it); an ``edited`` plan must not fly."""
    case = p.parent
    runner(["check", str(p)], what)
    runner(["replay", str(p), "--dry-run"], what)
    runner(["export", str(p), "-o", str(case / "csv")], what)
    runner(["sim", "--plan", str(p), "--duration", "0.02", "--record", str(case / "rec")], what)
    if plot:
        runner(["plot", str(p), "-o", str(case / "p.png")], what)
    if edited:
        code = runner(["fly", str(p), "--sim", "--yes", "--log", str(case / "log")], what, allowed=(1, 2))
        if code == 1:  # refused: it still leaves its log
            assert json.loads((case / "log" / "summary.json").read_text())["status"] == "refused", what


# --------------------------------------------------------------------------- plans


def test_fuzz_plan_files(runner: Runner) -> None:
    rng = random.Random(SEED)
    base = plan_to_dict(parallel_plan())
    text = json.dumps(base, indent=1)
    for n in range(80):
        case = runner.tmp / f"p{n}"
        case.mkdir()
        p = case / "plan.json"
        kind = rng.random()
        edited = True  # the hashes show the edit: fly refuses it
        if kind < 0.35:
            p.write_bytes(mutate_text(text, rng))
        else:
            doc = mutate(base, rng)
            if kind < 0.75:
                doc = rehash(doc)  # an edit the hashes do not show: the content itself must be judged
                edited = False
            edited = edited and doc != base
            try:
                p.write_text(json.dumps(doc))
            except ValueError:  # a self-referencing structure json cannot write
                continue
        plan_commands(runner, p, f"plan case {n}", plot=n % 6 == 0, edited=edited)
    assert runner.codes.get(2, 0) > 50 and runner.codes.get(1, 0) > 3 and runner.codes.get(0, 0) >= 1  # every outcome was reached



def pass_plan_edit(doc: dict[str, Any], rng: random.Random) -> None:
    """One edit of a field of plan version 2 (``via_mode: pass``): the version, a vehicle's
    ``via_mode``, the overlap of its legs (a leg's ``t0``/``duration``), a third leg moving with
    both, the mission's ``via_mode``/``via_tolerance``/``arrival_time: auto``/``arrival_slack``."""
    v = rng.choice(doc["vehicles"])
    segs = v["segments"]
    mission = doc["mission"]
    T = mission["arrival_time"]
    op = rng.randrange(10)
    if op == 0:
        doc["version"] = rng.choice([1, 3, 0, -2, "2", 2.0, None, 2**70, True])
    elif op == 1:
        v["via_mode"] = rng.choice(["stop", "PASS", "", "glide", None, 1, ["pass"], "pass" * 1000])
    elif op == 2:
        del v["via_mode"]
    elif op == 3:  # the second leg starts earlier or later: a wider, narrower, negative or inverted overlap
        t0 = rng.choice([-5.0, 0.0, 1e-9, segs[0]["t0"] + segs[0]["duration"], T - 1e-9, T, T + 1.0, 1e9, rng.uniform(-T, 2 * T)])
        segs[1]["t0"] = t0
        if rng.random() < 0.6:  # still ending at the arrival time
            segs[1]["duration"] = T - t0
    elif op == 4:
        segs[rng.randrange(len(segs))]["duration"] = rng.choice([0.0, -1.0, 1e-300, 5e-324, 1e9, T * 3, rng.uniform(0, T)])
    elif op == 5:  # a third leg moving together with both (at most two may)
        third = copy.deepcopy(segs[1])
        third["start"], third["goal"] = segs[1]["goal"], rng.choice([segs[0]["start"], [0.0, 0.0, 0.0], segs[1]["goal"]])
        third["t0"] = rng.choice([segs[0]["t0"] + 1.0, segs[1]["t0"], T - 1.0])
        third["duration"] = T - third["t0"]
        segs[1]["duration"] = rng.choice([segs[1]["duration"], third["t0"] - segs[1]["t0"] + 1.0])
        segs.append(third)
    elif op == 6:
        mission["via_tolerance"] = rng.choice([0.0, -1.0, 1e-12, 1e-3, 1e9, 1e10, "1", None, [1.0], True])
    elif op == 7:
        mission["via_mode"] = rng.choice(["stop", "glide", None, 0, ""])
        if rng.random() < 0.5:
            for w in mission["vehicles"]:
                w["via_mode"] = rng.choice(["stop", "pass", "x"])
    elif op == 8:
        mission["arrival_time"] = rng.choice(["auto", "AUTO", "auto ", "", None, 0.0, -T])
    else:
        mission["arrival_slack"] = rng.choice([1.0, 1.1, 0.5, 10.0, 11.0, "x", None, 1e308])


def test_fuzz_pass_plan_files(runner: Runner) -> None:
    """Version-2 plans: the new fields mutated (:func:`pass_plan_edit`), alone or with the
    structural mutations, through the same commands as version 1."""
    from planhelp import pass_parallel_plan

    rng = random.Random(SEED + 5)
    base = plan_to_dict(pass_parallel_plan())
    assert base["version"] == 2
    text = json.dumps(base, indent=1)
    for n in range(40):
        case = runner.tmp / f"q{n}"
        case.mkdir()
        p = case / "plan.json"
        kind = rng.random()
        edited = True
        if kind < 0.15:
            p.write_bytes(mutate_text(text, rng))
        else:
            doc = copy.deepcopy(base)
            for _ in range(rng.randint(1, 2)):
                pass_plan_edit(doc, rng)
            if kind > 0.8:
                doc = mutate(doc, rng)
            if rng.random() < 0.75:
                doc = rehash(doc)
                edited = False
            edited = edited and doc != base
            try:
                p.write_text(json.dumps(doc))
            except ValueError:
                continue
        plan_commands(runner, p, f"pass plan case {n}", plot=n % 5 == 0, edited=edited)
    assert runner.codes.get(2, 0) > 30 and runner.codes.get(1, 0) > 3 and runner.codes.get(0, 0) >= 5


# --------------------------------------------------------------------------- missions


def small_mission() -> dict[str, Any]:
    return {"name": "fuzz", "frame": "enu", "origin": {"lat": 47.4, "lon": 8.5, "alt": 488.0}, "arrival_time": 20.0,
            "limits": {"vmax": 5.0, "amax": 2.0}, "paz": {"diameter": 3.0, "height": 3.0}, "safe_distance": 1.0,
            "planner": {"strategy": "tau-h", "particles": 4, "iterations": 2, "seed": 1},
            "vehicles": [{"id": "a", "start": [0.0, 0.0, 5.0], "goal": [10.0, 0.0, 5.0]},
                         {"id": "b", "start": [0.0, 10.0, 5.0], "via": [[5.0, 10.0, 6.0]], "goal": [10.0, 10.0, 5.0]}]}


YAML_TRICKS = [
    "name: &n x\nname2: *n\n",
    "a: &a [1,1,1,1,1,1,1,1]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a]\nc: &c [*b,*b,*b,*b,*b,*b,*b,*b]\nd: &d [*c,*c,*c,*c,*c,*c,*c,*c]\n"
    "e: &e [*d,*d,*d,*d,*d,*d,*d,*d]\nf: &f [*e,*e,*e,*e,*e,*e,*e,*e]\ng: &g [*f,*f,*f,*f,*f,*f,*f,*f]\nname: *g\n",
    "&r [*r]\n", "!!python/object/apply:os.system [ls]\n", "name: !!binary aGVsbG8=\n", "? [a, b]\n: 1\n", "\t- x\n",
    "--- a\n--- b\n", "name: x\nname: y\n", "x: " + "9" * 5000 + "\n", "x: 0x" + "f" * 100 + "\n", "<<: *missing\n",
    "[" * 2000 + "]" * 2000 + "\n", "{a: " * 100 + "1" + "}" * 100 + "\n", "", "   \n", "~\n", "- 1\n- 2\n",
]


def test_fuzz_mission_files(runner: Runner) -> None:
    rng = random.Random(SEED + 1)
    base = small_mission()
    text = yaml.safe_dump(base, sort_keys=False)
    for n in range(50):
        m = runner.tmp / f"m{n}.yaml"
        kind = rng.random()
        if kind < 0.25:
            m.write_bytes(mutate_text(text, rng))
        elif kind < 0.4:
            m.write_text(rng.choice(YAML_TRICKS) + (text if rng.random() < 0.5 else ""))
        else:
            doc = mutate(base, rng)
            if "planner" in doc and isinstance(doc["planner"], dict):  # keep any planning that runs small
                doc["planner"].update(particles=4, iterations=2)
            try:
                m.write_text(yaml.safe_dump(doc, sort_keys=False))
            except (yaml.YAMLError, RecursionError, ValueError):
                continue
        runner(["plan", str(m), "-o", str(runner.tmp / f"o{n}.json"), "-q", "--iterations", "2", "--particles", "4"], f"mission case {n}")
        runner(["fly", str(m), "--iterations", "2", "--particles", "4", "--connect", "bad=udpin:nowhere", "--yes"],
               f"mission case {n}", allowed=(2,))
    assert runner.codes.get(2, 0) > 40



def pass_mission_edit(doc: dict[str, Any], rng: random.Random) -> None:
    """One edit of a mission field of issue 13: ``via_mode`` (mission or vehicle),
    ``via_tolerance``, ``arrival_time: auto``, ``arrival_slack``."""
    op = rng.randrange(5)
    if op == 0:
        doc["via_mode"] = rng.choice(["stop", "pass", "Pass", "", None, 1, ["pass"], "p" * 10_000])
    elif op == 1:
        rng.choice(doc["vehicles"])["via_mode"] = rng.choice(["stop", "pass", "glide", None, 0.0, {}])
    elif op == 2:
        doc["via_tolerance"] = rng.choice([0.0, -1.0, 1e-9, 1e-3, 0.5, 100.0, 1e9, 1e10, "1", None, True, [1.0]])
    elif op == 3:
        doc["arrival_time"] = rng.choice(["auto", "AUTO", "auto ", "Auto", "", None, 0.0, -1.0, 1e308, 1e9, [20.0], True, 20.0])
    else:
        doc["arrival_slack"] = rng.choice([1.0, 1.5, 10.0, 0.99, 10.01, 0.0, -1.0, "x", None, 1e308, True])


def test_fuzz_pass_mission_files(runner: Runner) -> None:
    """Missions with ``via_mode: pass`` and ``arrival_time: auto`` (the search plans several
    times), their fields mutated alone or with the structural mutations."""
    rng = random.Random(SEED + 6)
    base = small_mission()
    base.update(arrival_time="auto", arrival_slack=1.1, via_mode="pass", via_tolerance=0.5)
    base["vehicles"].append({"id": "c", "start": [0.0, 20.0, 5.0], "via": [[5.0, 22.0, 6.0]], "goal": [10.0, 20.0, 5.0],
                             "via_mode": "stop"})
    text = yaml.safe_dump(base, sort_keys=False)
    assert runner(["plan", str(_write(runner.tmp / "base.yaml", text)), "-o", str(runner.tmp / "base.json"), "-q"], "base") == 0
    for n in range(30):
        m = runner.tmp / f"pm{n}.yaml"
        if rng.random() < 0.15:
            m.write_bytes(mutate_text(text, rng))
        else:
            doc = copy.deepcopy(base)
            for _ in range(rng.randint(1, 3)):
                pass_mission_edit(doc, rng)
            if rng.random() < 0.2:
                doc = mutate(doc, rng)
                if isinstance(doc.get("planner"), dict):
                    doc["planner"].update(particles=4, iterations=2)
            try:
                m.write_text(yaml.safe_dump(doc, sort_keys=False))
            except (yaml.YAMLError, RecursionError, ValueError):
                continue
        out = runner.tmp / f"po{n}.json"
        code = runner(["plan", str(m), "-o", str(out), "-q", "--iterations", "2", "--particles", "4"], f"pass mission case {n}")
        if code == 0:  # what was planned is a plan: check proves it against the mission file
            assert runner(["check", str(out), "--mission", str(m)], f"pass mission case {n}") == 0
    assert runner.codes.get(2, 0) > 10 and runner.codes.get(0, 0) > 5


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- fleet files


def test_fuzz_fleet_files(runner: Runner) -> None:
    rng = random.Random(SEED + 2)
    base = {"vehicles": {"uav1": "udpin:0.0.0.0:14550", "uav2": {"connect": "tcp:10.0.0.2:5760", "autopilot": "px4", "sysid": 2},
                         "uav3": {"connect": "udpout:10.0.0.3:14550", "baud": 57600}}}
    text = yaml.safe_dump(base)
    outcomes = {"ok": 0, "error": 0}
    for n in range(80):
        f = runner.tmp / f"f{n}.yaml"
        kind = rng.random()
        if kind < 0.3:
            f.write_bytes(mutate_text(text, rng))
        elif kind < 0.45:
            f.write_text(rng.choice(YAML_TRICKS) + text)
        else:
            try:
                f.write_text(yaml.safe_dump(mutate(base, rng)))
            except (yaml.YAMLError, RecursionError, ValueError):
                continue
        try:
            load_fleet(f)
            outcomes["ok"] += 1
        except InputError as err:
            assert str(f) in str(err) and len(str(err)) < 20_000, f"fleet case {n}: {str(err)[:300]}"
            outcomes["error"] += 1
    assert outcomes["error"] > 50 and outcomes["ok"] > 0


# --------------------------------------------------------------------------- flight summaries


def test_fuzz_flight_summaries(runner: Runner) -> None:
    from gcs_tau.flight.flight import log_refusal

    rng = random.Random(SEED + 3)
    src = runner.tmp / "src"
    log_refusal(src, mission="m", reason="edited")
    base = json.loads((src / "summary.json").read_text())
    base.update(status="aborted", min_separation={"value": 1.2, "t": 3.0, "pair": ["uav1", "uav2"]}, arrival_spread=0.1,
                vehicles={"uav1": {"autopilot": "px4", "peak_tracking_error": 0.2, "setpoints_sent": 3,
                                   "abort_action": {"action": "hold", "command": "x", "confirmed": True}}},
                setpoint_timing={"count": 3, "rate_hz": 20.0, "late_p50_ms": 1.0}, options={"rate": 20.0, "yaw": "hold"})
    text = json.dumps(base)
    for n in range(60):
        log = runner.tmp / f"log{n}"
        log.mkdir()
        if rng.random() < 0.3:
            (log / "summary.json").write_bytes(mutate_text(text, rng))
        else:
            (log / "summary.json").write_text(json.dumps(mutate(base, rng)))
        runner(["report", str(log)], f"summary case {n}", allowed=(0, 2))
        runner(["report", str(log), "--json"], f"summary case {n}", allowed=(0, 2))
        runner(["replay", str(log), "--dry-run"], f"summary case {n}", allowed=(2,))  # no plan.json: not a flight log
    assert runner.codes.get(2, 0) > 60 and runner.codes.get(0, 0) > 5


# --------------------------------------------------------------------------- command lines


NUMBERS = ["nan", "inf", "-inf", "1e400", "-1", "0", "", "x", "1" * 400, "0x10", "1e-400", "3", "0.5", "250", "70000"]


def test_fuzz_command_lines(runner: Runner) -> None:
    from planhelp import straight_plan

    from gcs_tau.planning.planfile import save_plan

    rng = random.Random(SEED + 4)
    good = runner.tmp / "plan.json"
    save_plan(parallel_plan(), good)
    refused = runner.tmp / "refused.json"
    save_plan(straight_plan(), refused)  # does not verify: whatever the options, nothing flies
    options = {
        "sim": ["--vehicles", "--speedup", "--loss", "--latency", "--seed", "--base-port", "--out-base-port", "--gusts", "--noise",
                "--duration", "--drop-link", "--autopilot", "--signing-key", "--record"],
        "fly": ["--rate", "--speedup", "--min-battery", "--start-tolerance", "--link-timeout", "--max-tracking-error", "--yaw",
                "--sim-loss", "--sim-latency", "--sim-seed", "--autopilot", "--signing-key", "--abort", "--end", "--log", "--seed",
                "--particles", "--iterations"],
        "export": ["--rate", "--yaw", "-o"],
        "replay": ["--rate", "--yaw", "--autopilot", "--speedup", "--signing-key", "--sim-loss"],
        "plan": ["--seed", "--particles", "--iterations", "-o"],
    }
    for n in range(150):
        cmd = rng.choice(list(options))
        chosen = rng.sample(options[cmd], rng.randint(1, 3))
        args: list[str] = []
        for opt in chosen:
            value = rng.choice([*NUMBERS, "uav1=px4", "uav1=nan", "bogus", "short", "long enough key", "/proc/x", "hold"])
            args += [f"{opt}={value}"]
        if cmd == "sim":
            line = ["sim", "--vehicles", "2", *args] if "--vehicles" not in chosen else ["sim", *args]
            if "--duration" not in chosen:
                line += ["--duration", "0.02"]
            elif _number(next(a for a in args if a.startswith("--duration=")).split("=", 1)[1]) > 0.05:
                continue  # a valid, long simulation: not an input question
        elif cmd == "fly":
            line = ["fly", str(refused), "--sim", "--yes", *args]
            if "--log" not in chosen:
                line += ["--log", str(runner.tmp / f"log{n}")]
        elif cmd == "export":
            line = ["export", str(good), *args] + ([] if "-o" in chosen else ["-o", str(runner.tmp / f"csv{n}")])
        elif cmd == "replay":
            line = ["replay", str(good), "--dry-run", *args]
        else:
            line = ["plan", str(ROOT / "missions" / "paper-5uav.yaml"), *args, "-q"]
            if "--iterations" not in chosen:
                line += ["--iterations", "1"]
            if "--particles" not in chosen:
                line += ["--particles", "2"]
            if "-o" not in chosen:
                line += ["-o", str(runner.tmp / f"plan{n}.json")]
            if any(a.startswith(("--iterations=", "--particles=")) and a.split("=")[1] in ("250", "70000", "3" * 400) for a in line):
                continue  # a valid but long planning: not an input question
        runner(line, f"command case {n}: {line}", allowed=(0, 1, 2) if cmd != "fly" else (1, 2))
    assert runner.codes.get(2, 0) > 80 and runner.codes.get(0, 0) >= 3


def _number(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        return float("nan")
    return x if math.isfinite(x) else float("nan")


# --------------------------------------------------------------------------- planner edges (issue 11 item 7)


@pytest.mark.parametrize(("edit", "code"), [
    pytest.param(lambda m: m.update(arrival_time=1e308), 2, id="arrival_time-1e308"),  # beyond the documented bound
    pytest.param(lambda m: m["vehicles"][1].update(via=[m["vehicles"][1]["start"]]), 0, id="via-equals-start"),
    pytest.param(lambda m: m["vehicles"][1].update(via=[[5.0, 10.0, 6.0]] * 2), 0, id="two-equal-via-points"),
])
def test_planner_edges_are_planned_or_refused(runner: Runner, edit: Callable[[dict[str, Any]], None], code: int) -> None:
    """A repeated route point is planned (the vehicle holds there briefly); an arrival time beyond
    the documented bound is refused with a message (exit 2). (Long missions, arrival_time 1e6 and
    7,000 s, are planned in ``tests/test_planner.py``.)"""
    m = small_mission()
    edit(m)
    p = runner.tmp / "m.yaml"
    p.write_text(yaml.safe_dump(m))
    runner(["plan", str(p), "-o", str(runner.tmp / "o.json"), "-q"], "planner edge", allowed=(code,))


def test_a_plan_with_a_tiny_coupling_coefficient_is_judged_without_overflow(runner: Runner) -> None:
    doc = plan_to_dict(parallel_plan())
    doc["vehicles"][0]["segments"][0]["k"] = [1e-320, 0.4, 0.4]
    p = runner.tmp / "plan.json"
    p.write_text(json.dumps(rehash(doc)))
    runner(["check", str(p)], "k near 0")


def test_a_plan_with_a_ten_day_segment_is_verified_in_bounded_time(runner: Runner) -> None:
    doc = plan_to_dict(parallel_plan())
    doc["vehicles"][1]["segments"][0]["duration"] = 897651.0
    p = runner.tmp / "plan.json"
    p.write_text(json.dumps(rehash(doc)))
    runner(["check", str(p)], "a 10-day segment")
