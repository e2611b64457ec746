"""Real flight stacks on one link (issue 25, test 6(c)): real vehicles behind one MAVProxy (one
``--master`` per vehicle, one ``--out``), flown by gcs-tau through that single connection, each
vehicle told apart by its sysid: three ArduCopter 4.6 SITL, and a mixed fleet of ArduCopter SITL
(TCP) and PX4 1.15 SIH (its UDP offboard port) of the session's fleets.

MAVProxy runs with ``--streamrate -1``: by default it asks its first vehicle for every stream at
4 Hz (REQUEST_DATA_STREAM), which resets the 10 Hz position stream gcs-tau asked for to 4 Hz and
adds ~2 kB/s of streams nobody reads (measured: that vehicle's downlink 4.3 kB/s against 2.5 kB/s
for the other two, its position 4 Hz and 210 ms late, and the flight aborted at 0.52 m). And with
``--default-modules ""``, a router only: its default modules (parameters, waypoints, fence, terrain,
...) download every vehicle's parameters and handle every packet in Python, and behind them two
PX4 SIH offboard links (~27 kB/s each until gcs-tau turns them down) outran it on a loaded machine
(measured at load 10 on 2 cores: the COMMAND_ACKs of the turn-down 97 s late, then no ACK of
the OFFBOARD switch nor of the abort, and the flight aborted). It keeps its normal priority, the
ground station's: raised to PX4 SIH's, in the one flight tried so (load 14-19), the ground station's
setpoints had a 1.3 s gap, past PX4's 1 s offboard loss.

What MAVProxy does with the ground station's packets (MAVProxy 1.8, ``process_mavlink``): one with
a ``target_system`` goes to the master that vehicle's HEARTBEATs came from; one without (the GCS
HEARTBEAT, TIMESYNC) only to its first master. So only the first vehicle answers gcs-tau's TIMESYNC
(the others are taken as near: latency 0), and every vehicle hears MAVProxy's own GCS HEARTBEAT."""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest
from flyhelp import fly_cli
from realfleet import AC_RMS, PX4_RMS, PX4_SPREAD
from realflight import flight_figures, fly_real
from test_fly_forward import free_udp_port

from gcs_tau.flight.log import read_events, read_summary, read_track
from gcs_tau.mavlink.tlog import tlog_messages
from gcs_tau.sitl.fleet import RealVehicle
from gcs_tau.sitl.ring import AC_TOLERANCE, PX4_SIH_DRAG, PX4_TOLERANCE, ring_mission

pytestmark = [pytest.mark.timeout(420), pytest.mark.xdist_group("real-stacks"),
              pytest.mark.skipif(shutil.which(str(Path(sys.executable).parent / "mavproxy.py")) is None
                                 and not (Path(sys.executable).parent / "mavproxy.py").exists(),
                                 reason="mavproxy.py is not installed (pip install mavproxy)")]
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
MIXED_ARRIVAL = 14.0
"""s: the mixed fleet's crossing (16 m), shorter than the 20 s of the other crossings: one short flight."""


@contextlib.contextmanager
def mavproxy_router(vehicles: Sequence[RealVehicle], folder: Path) -> Iterator[str]:
    """MAVProxy with one ``--master`` per vehicle (its stack's connection: ArduCopter's TCP port,
    PX4 SIH's UDP offboard port) and one ``--out`` to a free UDP port; yields the ground station's
    connection string there (``udpin:127.0.0.1:PORT``). Stopped (SIGTERM, SIGKILL after 10 s) at the end."""
    port = free_udp_port()
    masters = [a for v in vehicles for a in ("--master", v.stack.connection)]
    router = subprocess.Popen([sys.executable, str(MAVPROXY), *masters, "--out", f"udp:127.0.0.1:{port}", "--daemon",
                               "--non-interactive", "--streamrate", "-1", "--default-modules", "",
                               "--state-basedir", str(folder / "mavproxy")],
                              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=folder)
    try:
        yield f"udpin:127.0.0.1:{port}"
    finally:
        router.terminate()
        try:
            router.wait(timeout=10)
        except subprocess.TimeoutExpired:
            router.kill()
            router.wait()


def shared_connect_args(vehicles: Sequence[RealVehicle], url: str) -> list[str]:
    """``--connect ID=URL@SYSID`` of every vehicle on the one connection ``url``, and each PX4 SIH's
    ``--drag-feed-forward`` (as :meth:`RealFleet.connect_args`)."""
    out: list[str] = []
    for v in vehicles:
        out += ["--connect", f"{v.id}={url}@{v.stack.sysid}"]
        if v.stack.kind == "px4":
            out += ["--drag-feed-forward", f"{v.id}={PX4_SIH_DRAG:g}"]
    return out


def standing_apart(chosen: Sequence[RealVehicle], others: Sequence[RealVehicle], most: int, apart: float = 3.0) -> list[RealVehicle]:
    """Up to ``most`` vehicles of ``others`` standing at least ``apart`` m from every vehicle of ``chosen``
    and from each other. The session's two fleets share one ring: after a crossing of one fleet alone
    its vehicles stand on the other fleet's points (two simulators, no collision), where no plan of
    both could start."""
    out: list[RealVehicle] = []
    for o in others:
        if len(out) < most and all(float(np.linalg.norm(o.ground[:2] - v.ground[:2])) >= apart for v in [*chosen, *out]):
            out.append(o)
    return out


def assert_own_tlogs(log: Path, vehicles: Sequence[RealVehicle]) -> None:
    """Each vehicle's tlog holds only its own traffic and the ground station's (MAVProxy's GCS
    HEARTBEATs, sysid 255, come through too)."""
    for v in vehicles:
        assert {m.get_srcSystem() for m in tlog_messages(log / f"{v.id}.tlog")} <= {v.stack.sysid, 255}, v.id


def test_three_ardupilot_sitl_behind_one_mavproxy_fly_through_one_connection(ardupilot_fleet, tmp_path, real_figures):
    vehicles = ardupilot_fleet.vehicles
    log = tmp_path / "log"
    with mavproxy_router(vehicles, tmp_path) as url:
        mission = ring_mission(tmp_path / "ac-shared.yaml", "ac-shared", vehicles, tolerance=AC_TOLERANCE)
        code = fly_cli("fly", str(mission), *shared_connect_args(vehicles, url), "--yes", "--end", "land", "--log", str(log))
    fig = flight_figures(log)
    real_figures("3 ArduCopter SITL behind one MAVProxy, one connection", fig)
    s = read_summary(log)
    assert code == 0, s["reason"]
    (link,) = s["links"].values()
    assert link["vehicles"] == [v.id for v in vehicles]
    for v in vehicles:
        f = fig["vehicles"][v.id]
        assert f["rms"] <= AC_RMS and f["max"] <= AC_TOLERANCE, (v.id, f)
        assert s["vehicles"][v.id]["traffic"]["mission"]["up_Bps"] > 0
    assert_own_tlogs(log, vehicles)


def test_a_mixed_ardupilot_and_px4_fleet_behind_one_mavproxy_flies_through_one_connection(ardupilot_fleet, px4_fleet, tmp_path, real_figures):
    """Two ArduCopter SITL (TCP masters) and one or two PX4 SIH (UDP masters) on one router port: PX4's
    offboard streams are turned down through the router (SET_MESSAGE_INTERVAL to its sysid), its
    OFFBOARD and ArduCopter's GUIDED are set through it, and the fleet flies one plan."""
    ac = ardupilot_fleet.pick("ac1", "ac2")
    px = standing_apart(ac, px4_fleet.vehicles, 2)  # two when the fleets stand interleaved, else one
    assert px, [(v.id, v.ground) for v in [*ardupilot_fleet.vehicles, *px4_fleet.vehicles]]
    vehicles = [ac[0], *px[:1], ac[1], *px[1:]]

    def fly(folder: Path, log: Path) -> int:
        with mavproxy_router(vehicles, folder) as url:
            mission = ring_mission(folder / "mixed-shared.yaml", "mixed-shared", vehicles, tolerance=PX4_TOLERANCE,
                                   arrival_time=MIXED_ARRIVAL)
            return fly_cli("fly", str(mission), *shared_connect_args(vehicles, url), "--yes", "--end", "land", "--log", str(log))

    code, log = fly_real(ardupilot_fleet, vehicles, tmp_path, fly)  # flown again once if a PX4 SIH starved by itself
    fig = flight_figures(log)
    real_figures(f"2 ArduCopter + {len(px)} PX4 behind one MAVProxy, one connection", fig)
    s = read_summary(log)
    assert code == 0 and s["status"] == "completed", s["reason"]
    assert fig["arrival_spread"] < PX4_SPREAD and fig["flown_separation"] >= s["safe_distance"], fig
    (link,) = s["links"].values()
    assert link["vehicles"] == [v.id for v in vehicles]
    assert {v.id: s["vehicles"][v.id]["autopilot"] for v in vehicles} == {v.id: v.stack.autopilot for v in vehicles}
    events = read_events(log)
    quieted = {e["vehicle"] for e in events if e["event"] == "streams quieted"}
    assert quieted >= {v.id for v in px}, quieted
    for v in vehicles:
        f = fig["vehicles"][v.id]
        # the bar of the mixed fleet flown with one connection per vehicle (test_real_fleets.py): its PAZ, sized
        # for PX4's 2 m tolerance, makes the planner send ArduCopter faster than in its own crossings
        assert f["rms"] <= PX4_RMS and f["max"] <= PX4_TOLERANCE and f["end_error"] <= PX4_TOLERANCE, (v.id, f)
        mode = "OFFBOARD" if v.stack.kind == "px4" else "GUIDED"
        assert mode in set(read_track(log / "track" / f"{v.id}.csv").mode), v.id
        assert s["vehicles"][v.id]["traffic"]["mission"]["up_Bps"] > 0
    assert_own_tlogs(log, vehicles)
