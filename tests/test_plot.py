"""`gcs-tau plot`: plan and flight figures render headless to non-trivial PNG, SVG and HTML."""

from __future__ import annotations

import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from planhelp import PLOT_MISSION

from gcs_tau import cli
from gcs_tau.core.missionfile import mission_from_dict
from gcs_tau.flight.logfolder import load_flight
from gcs_tau.planning.planfile import Plan, save_plan
from gcs_tau.planning.planner import plan_mission
from gcs_tau.plot.flight import flight_figure, plot_flight
from gcs_tau.plot.plan import plan_figure, plot_plan
from gcs_tau.plot.series import most_endangered, pairwise_distances

MISSION = PLOT_MISSION


@pytest.fixture(scope="module")
def plan() -> Plan:
    return plan_mission(mission_from_dict(MISSION, "<test>"))


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_plan_figure_has_every_panel(plan: Plan) -> None:
    fig, series = plan_figure(plan)
    assert len(fig.axes) == 10  # 3D, top view, endangered distances, min separation, 3 velocity, 3 acceleration
    ax3 = fig.axes[0]
    assert ax3.name == "3d"
    assert len(ax3.get_lines()) == 3  # one path per vehicle
    labels = [t.get_text() for t in ax3.get_legend().get_texts()]
    assert {"start", "goal", "via point", "middle point M"} <= set(labels)
    # distance panel: one curve per other vehicle + PAZ and safe-distance lines
    dist_ax = fig.axes[2]
    assert len(dist_ax.get_lines()) == 2 + 2
    assert series.p.shape == (3, series.t.size, 3)
    # the fleet's minimum separation is the minimum over pairs at every time
    d = np.linalg.norm(series.p[:, None] - series.p[None], axis=-1)
    d[np.arange(3), np.arange(3)] = np.inf
    assert np.allclose(series.min_sep, d.min(axis=(0, 1)))
    # velocity panels against +-vmax
    vx = fig.axes[4]
    ys = [ln.get_ydata() for ln in vx.get_lines()]
    assert any(np.allclose(y, 5.0) for y in ys) and any(np.allclose(y, -5.0) for y in ys)


def test_most_endangered_is_in_the_closest_pair_and_most_exposed() -> None:
    t = np.linspace(0.0, 10.0, 101)
    p = np.zeros((5, t.size, 3))
    p[0] = [0.0, 0.0, 0.0]  # 0 and 1: 2.5 m apart all the time, the most exposed vehicles,
    p[1] = [2.5, 0.0, 0.0]  # but never the closest
    p[2, :, 0], p[2, :, 1], p[2, :, 2] = 20.0, -10.0 + 2.0 * t, 1.0  # passes 1 m over vehicle 3 at t = 5 s
    p[3] = [20.0, 0.0, 0.0]  # 3 and 4: 2.5 m apart all the time
    p[4] = [22.5, 0.0, 0.0]
    dist = pairwise_distances(p)
    closest = dist.min(axis=(1, 2))
    assert np.allclose(closest, [2.5, 2.5, 1.0, 1.0, 2.5])  # 2 and 3 are the closest pair: they tie
    # the tie goes to 3, within 3 m of someone all the time; 2 is only near 3 for about 3 s
    assert most_endangered(dist, t, danger=3.0) == 3
    # without vehicle 4, 3 is as exposed as 2 and the lower index wins
    assert most_endangered(pairwise_distances(p[:4]), t, danger=3.0) == 2


def test_plot_plan_png_svg_html(plan: Plan, tmp_path: Path) -> None:
    png = plot_plan(plan, tmp_path / "p.png")
    w, h = _png_size(png.read_bytes())
    assert (w, h) == (1500, 1700)
    assert png.stat().st_size > 100_000  # curves drawn, not an empty canvas
    svg = plot_plan(plan, tmp_path / "p.svg")
    root = ET.parse(svg).getroot()
    assert root.tag.endswith("svg")
    assert svg.stat().st_size > 100_000
    page = plot_plan(plan, tmp_path / "p.html").read_text()  # the interactive page: tests/test_plot_page.py
    assert page.startswith("<!DOCTYPE html>")
    assert "plot-test" in page and "minimum separation" in page
    with pytest.raises(Exception, match="unsupported file type"):
        plot_plan(plan, tmp_path / "p.pdf")


def test_plot_command_on_a_plan_file(plan: Plan, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "plan.json"
    save_plan(plan, path)
    assert cli.main(["plot", str(path)]) == 0
    assert _png_size((tmp_path / "plan.png").read_bytes()) == (1500, 1700)
    assert "wrote" in capsys.readouterr().out
    assert cli.main(["plot", str(path), "-o", str(tmp_path / "x.gif")]) == 2
    assert "unsupported file type" in capsys.readouterr().err
    assert cli.main(["plot", str(tmp_path / "missing.json")]) == 2
    (tmp_path / "bad.json").write_text("{}")
    assert cli.main(["plot", str(tmp_path / "bad.json")]) == 2
    empty = tmp_path / "empty-dir"
    empty.mkdir()
    assert cli.main(["plot", str(empty)]) == 2
    assert "not a flight log folder" in capsys.readouterr().err


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real flight: the 3-vehicle mission flown on the simulated fleet (loopback, speedup 10)."""
    root = tmp_path_factory.mktemp("flight")
    mission = root / "m.yaml"
    import yaml

    mission.write_text(yaml.safe_dump(MISSION))
    log = root / "log"
    res = subprocess.run([sys.executable, "-m", "gcs_tau", "fly", str(mission), "--sim", "--yes", "--speedup", "10",
                          "--log", str(log), "--max-tracking-error", "5"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    return log


def test_plot_flight_log(flight_log: Path, tmp_path: Path) -> None:
    data = load_flight(flight_log)
    assert data.clock_known
    assert set(data.tracks) == set(data.telemetry) == {"a", "b", "c"}
    tel = data.telemetry["a"]
    # the simulated ArduPilot sends VFR_HUD only when asked, as ArduCopter 4.6 SITL: no thrust in its tlog
    assert tel.t_att.size >= 10 and tel.thrust.size == 0 and tel.thrust_source == ""  # ATTITUDE at the flight's 1 Hz
    # attitude samples cover the mission on the mission clock
    assert tel.t_att.min() < 0.0 < MISSION["arrival_time"] < tel.t_att.max()
    assert np.all(np.abs(tel.roll) < np.radians(45.0))
    fig = flight_figure(data)
    assert len(fig.axes) == 7  # 3D, top view, roll, pitch, thrust, tracking error, min separation
    assert len(fig.axes[0].get_lines()) >= 2 * 3  # planned and flown per vehicle
    out = plot_flight(flight_log, tmp_path / "flight.png")
    assert _png_size(out.read_bytes()) == (1500, 1400)
    page = plot_flight(flight_log, tmp_path / "flight.html").read_text()
    assert "flown minimum separation" in page and "not in the telemetry" in page
    assert cli.main(["plot", str(flight_log)]) == 0
    assert (flight_log / "flight.png").stat().st_size > 50_000


def test_the_thrust_is_vfr_hud_throttle_when_the_tlog_has_it(tmp_path: Path) -> None:
    from gcs_tau.flight.logfolder import read_tlog
    from gcs_tau.mavlink.dialect import mavlink
    from gcs_tau.mavlink.tlog import TlogWriter

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    tlog = TlogWriter(tmp_path / "p.tlog")
    for k in range(4):  # what PX4 sends (VFR_HUD, the flight's 2 Hz) beside ATTITUDE
        tlog.write(mav.attitude_encode(k * 500, 0.1, -0.1, 0.0, 0.0, 0.0, 0.0).pack(mav), 1000.0 + k * 0.5)
        tlog.write(mav.vfr_hud_encode(0.0, 0.0, 0, 40 + k, 3.0, 0.0).pack(mav), 1000.0 + k * 0.5)
    tlog.close()
    tel = read_tlog(tmp_path / "p.tlog", (1000.0, 1.0))
    assert tel.thrust_source == "VFR_HUD.throttle" and list(tel.thrust) == [40.0, 41.0, 42.0, 43.0]
    assert np.allclose(tel.t_thr, [0.0, 0.5, 1.0, 1.5]) and np.allclose(tel.roll, 0.1)


def test_inserted_waypoints_and_delays_are_drawn(tmp_path: Path) -> None:
    from gcs_tau.core.trajectory import Trajectory

    mission = mission_from_dict({**MISSION, "vehicles": MISSION["vehicles"][:2]}, "<test>")
    a, b = mission.vehicles
    # a: start -> inserted waypoint -> via -> goal, delayed by 1 s; b: start -> via -> goal
    ta = Trajectory.from_points("tau-h", [a.start, (2.0, 1.0, 6.0), a.via[0], a.goal], [1.0, 3.0, 6.0, 10.0],
                                [[0.6, 0.7, 0.8]] * 3)
    tb = Trajectory.from_points("tau-h", [b.start, b.via[0], b.goal], [0.0, 5.0, 10.0], [[0.6, 0.7, 0.8]] * 2)
    plan = Plan(mission, "tau-h", 3, True, "cr-iiw", {"a": ta, "b": tb})
    fig, series = plan_figure(plan)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "inserted waypoint" in labels and "via point" in labels
    # a holds at its start until its delayed start
    before = series.t < 1.0
    assert np.allclose(series.p[0, before], a.start)
    assert "cr-iiw" in fig.get_suptitle()
    assert plot_plan(plan, tmp_path / "iiw.svg").stat().st_size > 50_000


def test_where_pass_vehicles_went_through_their_via_points_is_drawn() -> None:
    from gcs_tau.core.trajectory import Segment, Trajectory

    mission = mission_from_dict({**MISSION, "via_mode": "pass", "via_tolerance": 2.0,
                                 "vehicles": MISSION["vehicles"][:2]}, "<test>")
    a, b = mission.vehicles
    ta = Trajectory((Segment("tau-h", 0.0, 6.5, a.start, a.via[0], (0.8, 0.9, 1.0)),
                     Segment("tau-h", 3.5, 6.5, a.via[0], a.goal, (0.9, 0.8, 1.0))), "pass")
    tb = Trajectory.from_points("tau-h", [b.start, b.via[0], b.goal], [0.0, 5.0, 10.0], [[0.6, 0.7, 0.8]] * 2)
    plan = Plan(mission, "tau-h", 3, True, "global", {"a": ta, "b": tb})
    fig, _ = plan_figure(plan)
    ax3 = fig.axes[0]
    labels = [t.get_text() for t in ax3.get_legend().get_texts()]
    assert "passed (closest to the via point)" in labels
    (ps,) = ta.passes()
    # a line from the via point to the closest point of a's path; b stops at its via point: no line
    joins = [ln for ln in ax3.get_lines() if len(ln.get_xdata()) == 2]
    assert len(joins) == 1
    x, y = joins[0].get_xdata(), joins[0].get_ydata()
    assert np.allclose([x[0], y[0]], a.via[0][:2]) and np.allclose([x[1], y[1]], ps.point[:2])
    assert 0.0 < ps.distance < 2.0
