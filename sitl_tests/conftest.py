"""Fleet fixtures for the SITL-style tests: a simulated fleet per test, always torn down.

``sim_fleet(spawns, **options)`` starts a :class:`gcs_tau.sim.SimFleet` (its own
process, free loopback ports) and returns it; every fleet a test started is closed and
its process reaped at teardown, also when the test fails. ``plan_fleet(plan, autopilot=...)``
does the same with one vehicle below each plan start. ``SIM_SPEEDUP`` (environment
``GCS_TAU_SIM_SPEEDUP``, default 2) is the speedup used when a test does not choose one.

Real flight stacks (``ardupilot_fleet``, ``px4_fleet``, ``fresh_stacks``): see the section
below; they are skipped with the reason when the stacks are not there.
"""

from __future__ import annotations

import atexit
import json
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest
from realfleet import STACKS_DIR, STACKS_MISSING
from realflight import describe

from gcs_tau.core.fileio import atomic_write_text
from gcs_tau.sim import SimFleet, VehicleSpawn, default_spawns, spawns_for_plan
from gcs_tau.sitl.fleet import RealFleet
from gcs_tau.sitl.ring import start_ring
from gcs_tau.sitl.stacks import PX4_NICE, StackFleet

SIM_SPEEDUP = float(os.environ.get("GCS_TAU_SIM_SPEEDUP", "2"))


@pytest.fixture
def sim_speedup() -> float:
    """The default sim speedup of the SITL-style tests."""
    return SIM_SPEEDUP


@pytest.fixture
def sim_fleet() -> Iterator[Callable[..., SimFleet]]:
    """Factory: ``sim_fleet(spawns, speedup=..., loss=..., signing_key=..., ...) -> SimFleet`` (started)."""
    fleets: list[SimFleet] = []

    def start(spawns: Sequence[VehicleSpawn], **options: Any) -> SimFleet:
        options.setdefault("speedup", SIM_SPEEDUP)
        fleet = SimFleet(spawns, **options)
        fleets.append(fleet)
        fleet.start()
        return fleet

    yield start
    for fleet in fleets:
        fleet.close()


@pytest.fixture
def plan_fleet(sim_fleet: Callable[..., SimFleet]) -> Callable[..., SimFleet]:
    """Factory: ``plan_fleet(plan, autopilot="ardupilot" | {id: ap}, **options) -> SimFleet``."""

    def start(plan: Any, autopilot: str | Mapping[str, str] = "ardupilot", **options: Any) -> SimFleet:
        return sim_fleet(spawns_for_plan(plan, autopilot), **options)

    return start


@pytest.fixture
def row_fleet(sim_fleet: Callable[..., SimFleet]) -> Callable[..., SimFleet]:
    """Factory: ``row_fleet(n, autopilot="ardupilot", **options)``: n vehicles in a row, 5 m apart."""

    def start(n: int, autopilot: str = "ardupilot", **options: Any) -> SimFleet:
        return sim_fleet(default_spawns(n, autopilot), **options)

    return start


# --------------------------------------------------------------------------- real flight stacks
#
# The ``test_real_*`` tests fly real ArduCopter 4.6 SITL and PX4 1.15 SIH vehicles
# (``gcs_tau.sitl.stacks``, from ``$GCS_TAU_SITL_DIR`` or ``../shared/sitl``). The session's
# fleets are started when the first test using one begins (not beside the unit tests or the
# fleets that ``test_real_faults.py`` and ``test_real_onboard.py`` boot, whose CPU the PX4 stacks would share), and are
# stopped after the last test that uses them (and at the end of the session in any case, also
# on failure or Ctrl-C). Between their tests every ArduCopter is held (``StackFleet.hold``:
# ArduCopter SITL runs only while a client is connected), during a test its port is the test's.
# Without the stacks those tests are skipped with the reason.

FLEET_LAYOUTS: dict[str, list[tuple[str, str, float]]] = {
    # id, stack, ring angle (deg): ArduCopter and PX4 vehicles interleaved on one ring
    "ardupilot_fleet": [("ac1", "arducopter", 0.0), ("ac2", "arducopter", 120.0), ("ac3", "arducopter", 240.0)],
    "px4_fleet": [("px1", "px4", 60.0), ("px2", "px4", 180.0), ("px3", "px4", 300.0)],
}
"""The session's real fleets, by fixture name."""


class _RealStacks:
    """The session's real fleets: started before their first test, stopped after their last test."""

    def __init__(self) -> None:
        self.stacks: StackFleet | None = None
        self.fleets: dict[str, RealFleet] = {}
        self.wanted: list[str] = []
        self.last_user: dict[str, str] = {}
        self.figures: list[tuple[str, dict, Path]] = []
        self.notes: list[str] = []
        """lines for the session summary: vehicles power-cycled before or during a test
        (:meth:`RealFleet.settle`, :func:`gcs_tau.sitl.fleet.recover`), with why; a PX4 SIH left at normal priority"""
        self.unraised = False
        self.watched: dict[int, tuple[RealFleet, int]] = {}
        """the fleets tests flew (``id`` -> the fleet and how many of its power-cycles are noted)"""

    def note_restarts(self, fleet: RealFleet, when: str) -> None:
        """Note ``fleet``'s power-cycles not yet noted ("real stack power-cycled WHEN: why")."""
        _, seen = self.watched.get(id(fleet), (fleet, 0))
        self.notes += [f"real stack power-cycled {when}: {r}" for r in fleet.restarted[seen:]]
        self.watched[id(fleet)] = (fleet, len(fleet.restarted))

    def start(self) -> None:
        if STACKS_MISSING or not self.wanted or self.stacks is not None:
            return
        self.stacks = StackFleet(STACKS_DIR)
        for name in self.wanted:
            self.fleets[name] = start_ring(self.stacks, FLEET_LAYOUTS[name])

    def use(self, name: str) -> RealFleet | None:
        """The fleet ``name`` for a test: its ArduCopter ports let go for the test's ground station,
        its PX4 SIH raised again (:meth:`StackFleet.raise_priority`: threads started since too)."""
        fleet = self.fleets.get(name)
        if fleet is not None and self.stacks is not None:
            self.stacks.let_go([v.stack for v in fleet.vehicles])
            for v in fleet.vehicles:
                if v.stack.kind == "px4" and not self.stacks.raise_priority(v.stack) and not self.unraised:
                    self.unraised = True
                    self.notes.append(f"real stack {v.id} (PX4 SIH) could not be raised to nice {PX4_NICE} "
                                      "(the user may not raise priorities): its simulated sensors may starve")
        return fleet

    def hold_all(self) -> None:
        """Hold every living ArduCopter of the session's fleets again (after a test)."""
        if self.stacks is None:
            return
        for fleet in self.fleets.values():
            for v in fleet.vehicles:
                if v.stack.alive():
                    self.stacks.hold(v.stack)

    def release(self, name: str) -> None:
        fleet = self.fleets.pop(name, None)
        if fleet is not None and self.stacks is not None:
            for v in fleet.vehicles:
                self.stacks.remove(v.stack)

    def close(self) -> None:
        if self.stacks is not None:
            self.stacks.close()
        self.fleets.clear()


_REAL = _RealStacks()
atexit.register(_REAL.close)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Each simulated-fleet test file of ``sitl_tests/`` its own xdist group (its flights one after the other, by
    one worker): the two workers beside the real-stack group's take the files as they free up, so at most two
    simulated flights (at the tests' speed-up, ~40 % of a core each) fly at once beside the real stacks."""
    here = Path(__file__).resolve().parent
    for item in items:
        path = Path(str(item.path)).resolve()
        if path.parent == here and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(f"sim-fleet:{path.stem}"))


def pytest_collection_finish(session: pytest.Session) -> None:
    for item in session.items:
        for name in getattr(item, "fixturenames", ()):
            if name in FLEET_LAYOUTS:
                if name not in _REAL.wanted:
                    _REAL.wanted.append(name)
                _REAL.last_user[name] = item.nodeid


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    if set(FLEET_LAYOUTS) & set(getattr(item, "fixturenames", ())):
        _REAL.start()


def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None) -> None:
    for fleet, _ in list(_REAL.watched.values()):  # a flight flown again, a sensor stopped on purpose
        _REAL.note_restarts(fleet, f"during {item.nodeid}")
    for name, last in list(_REAL.last_user.items()):
        if last == item.nodeid:
            _REAL.release(name)
    _REAL.hold_all()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    _REAL.close()
    workeroutput = getattr(session.config, "workeroutput", None)
    if workeroutput is not None:  # a pytest-xdist worker: its figures go to the controller's summary
        workeroutput["real_figures"] = json.dumps([(name, fig, str(path)) for name, fig, path in _REAL.figures])
        workeroutput["real_notes"] = json.dumps(_REAL.notes)


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node: Any, error: Any) -> None:
    """pytest-xdist controller: a worker's real-stack figures, for the summary."""
    out = getattr(node, "workeroutput", {})
    for name, fig, path in json.loads(out.get("real_figures", "[]")):
        _REAL.figures.append((name, fig, Path(path)))
    _REAL.notes += json.loads(out.get("real_notes", "[]"))


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if _REAL.figures:
        terminalreporter.section("real flight stacks: figures of each flight")
        for name, fig, path in _REAL.figures:
            terminalreporter.write_line(describe(name, fig))
            terminalreporter.write_line(f"    ({path})")
    for line in _REAL.notes:
        terminalreporter.write_line(line)


def _real_fleet(name: str) -> RealFleet:
    if STACKS_MISSING:
        pytest.skip(STACKS_MISSING)
    fleet = _REAL.use(name)
    if fleet is None:  # asked for after its release (a test selected twice): not started
        pytest.skip(f"the real fleet {name} was not started for this session")
    return _ready(fleet)


def _ready(fleet: RealFleet) -> RealFleet:
    """``fleet`` settled and spread out for the current test, each power-cycle that took noted for
    the session summary ("real stack power-cycled before TEST: why"; those during the test, when
    it ends)."""
    # power-cycles a vehicle an earlier test left unable to fly (flight termination, a hung or dead
    # stack) or too close to another after an abort
    fleet.ready()
    _REAL.note_restarts(fleet, f"before {os.environ.get('PYTEST_CURRENT_TEST', '?').split(' ')[0]}")
    return fleet


@pytest.fixture(scope="session")
def ready_fleet() -> Callable[[RealFleet], RealFleet]:
    """``ready_fleet(fleet)``: a test's own real fleet on the ground, disarmed, where it says it
    stands, no two vehicles inside each other's PAZ (:meth:`RealFleet.settle`,
    :meth:`RealFleet.spread_out`), its power-cycles listed in the session summary as the session
    fleets' are."""
    return _ready


@pytest.fixture
def ardupilot_fleet() -> RealFleet:
    """Three real ArduCopter 4.6 SITL vehicles (ac1-ac3) on the ground, disarmed, booted."""
    return _real_fleet("ardupilot_fleet")


@pytest.fixture
def px4_fleet() -> RealFleet:
    """Three real PX4 1.15 SIH vehicles (px1-px3) on the ground, disarmed, booted."""
    return _real_fleet("px4_fleet")


@pytest.fixture
def real_figures(tmp_path: Path) -> Callable[[str, dict], None]:
    """``real_figures(name, figures)``: keep a flight's figures for the session's summary (printed
    at its end, captured output or not) and write them to ``figures.json`` in the test's folder."""
    def keep(name: str, fig: dict) -> None:
        path = tmp_path / "figures.json"
        atomic_write_text(path, json.dumps({"name": name, **fig}, indent=1) + "\n")
        _REAL.figures.append((name, fig, path))

    return keep


@pytest.fixture
def flown_figures() -> Callable[[str], tuple[dict, Path] | None]:
    """``flown_figures(name)``: the figures (and their ``figures.json``) of a flight an earlier test of
    this worker kept with :func:`real_figures` under ``name`` (the last one), or None: a test compares
    with a flight the session flew anyway instead of flying it again."""
    def find(name: str) -> tuple[dict, Path] | None:
        found = [(fig, path) for n, fig, path in _REAL.figures if n == name]
        return found[-1] if found else None

    return find


def _own_stacks() -> Iterator[StackFleet]:
    """An empty :class:`StackFleet`, closed (every stack it started stopped) when the fixture ends; skipped
    with the reason when the stacks are not there."""
    if STACKS_MISSING:
        pytest.skip(STACKS_MISSING)
    with StackFleet(STACKS_DIR) as stacks:
        yield stacks


@pytest.fixture
def fresh_stacks() -> Iterator[StackFleet]:
    """An empty :class:`StackFleet` for stacks a test starts itself (stopped after the test)."""
    yield from _own_stacks()


@pytest.fixture(scope="module")
def module_stacks() -> Iterator[StackFleet]:
    """An empty :class:`StackFleet` for a test module's own fleet (``test_real_faults.py``,
    ``test_real_onboard.py``: stopped after the module's last test)."""
    yield from _own_stacks()
