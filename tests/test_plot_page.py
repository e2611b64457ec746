"""The interactive page's data (no browser): samples on the trajectories, the closest pair as the verifier
finds it, flown tracks against the plan, the page self-contained and in the mission frame."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
from planhelp import PLOT_MISSION, straight_plan

from gcs_tau import cli
from gcs_tau.core.missionfile import mission_from_dict, mission_to_dict
from gcs_tau.core.trajectory import Segment, Trajectory
from gcs_tau.flight.log import Track
from gcs_tau.planning.planfile import Plan, save_plan
from gcs_tau.planning.planner import plan_mission
from gcs_tau.planning.verify import verify_plan
from gcs_tau.plot.interactive import ellipsoid_mesh, figure_3d, page_html
from gcs_tau.plot.pagedata import MAX_FRAMES, flight_page_data, frame_times, plan_page_data

MISSION = {**PLOT_MISSION, "name": "page-test", "paz": {"diameter": 3.0, "height": 2.0}, "safe_distance": 0.8}
"""The figure tests' mission with an ellipsoidal PAZ (D != L)."""


@pytest.fixture(scope="module")
def plan() -> Plan:
    return plan_mission(mission_from_dict(MISSION, "<test>"))


def test_every_vehicle_is_sampled_on_its_trajectory(plan: Plan) -> None:
    d = plan_page_data(plan, "t")
    assert d.ids == tuple(plan.trajectories)
    for k, vid in enumerate(d.ids):
        tr = plan.trajectories[vid]
        assert np.allclose(d.path[k], tr.state(d.t)[0], rtol=0.0, atol=1e-12)
        assert np.allclose(d.frame_p[k], tr.state(d.frame_t)[0], rtol=0.0, atol=1e-12)
        assert np.allclose(d.starts[k], tr.start) and np.allclose(d.goals[k], tr.goal)
    assert d.t[0] == 0.0 and d.t[-1] == pytest.approx(plan.mission.arrival_time)
    assert d.frame_t[0] == 0.0 and d.frame_t[-1] == pytest.approx(plan.mission.arrival_time)
    # the PAZ drawn around each vehicle is the ellipsoid of Eq. 13: D/2 across, L/2 up
    assert np.allclose(d.paz_semi_axes, [1.5, 1.5, 1.0])


def test_the_closest_pair_is_the_verifiers(plan: Plan) -> None:
    d = plan_page_data(plan, "t")
    sep = verify_plan(plan).min_separation
    assert d.closest is not None
    assert d.closest.pair == sep.pair
    assert d.closest.value == pytest.approx(sep.value, abs=1e-9)
    assert d.closest.t == pytest.approx(sep.t, abs=1e-9)
    # the slider stops at that moment, and the two vehicles are that far apart there
    k = int(np.argmin(np.abs(d.frame_t - sep.t)))
    assert d.frame_t[k] == pytest.approx(sep.t, abs=1e-6)
    i, j = (d.ids.index(v) for v in sep.pair)
    assert np.linalg.norm(d.frame_p[i, k] - d.frame_p[j, k]) == pytest.approx(sep.value, abs=1e-5)
    # the sampled separation never goes below the proven minimum (it is sampled coarser)
    assert d.min_sep.min() >= sep.value - 1e-9


def test_the_slider_is_bounded_for_long_missions() -> None:
    t = frame_times(10_000.0, [1234.5678])
    assert len(t) <= MAX_FRAMES + 1 and 1234.5678 in t and t[0] == 0.0 and t[-1] == 10_000.0
    assert np.all(np.diff(t) > 0)


def test_a_flight_page_puts_the_track_beside_its_plan() -> None:
    plan = straight_plan()
    offset = np.array([0.0, 0.3, 0.0])
    tracks = {}
    for vid, tr in plan.trajectories.items():
        t = np.linspace(-2.0, plan.mission.arrival_time + 3.0, 500)
        p = tr.state(np.clip(t, 0.0, None))[0] + offset
        tracks[vid] = Track(t, p, np.zeros_like(p))
    del tracks["uav5"]  # a vehicle without telemetry
    summary = {"tracking_limit": 0.5, "abort_reason": "tracking error of uav2 is 0.6 m (limit 0.5 m)",
               "vehicles": {"uav1": {"rms_tracking_error": 0.3, "peak_tracking_error": 0.31, "position_error_at_arrival": 0.3,
                                     "arrival_time_error": 0.05}}}
    d = flight_page_data(plan, tracks, summary, "flight")
    assert set(d.flown) == {"uav1", "uav2", "uav3", "uav4"}
    for vid, f in d.flown.items():
        assert f.t.min() >= 0.0 and f.t.max() <= plan.mission.arrival_time  # the mission part only
        assert np.allclose(f.error, 0.3, atol=1e-9)
        k = d.ids.index(vid)
        assert np.allclose(d.frame_flown[k], d.frame_p[k] + offset, atol=1e-3)
    assert np.isnan(d.frame_flown[d.ids.index("uav5")]).all()
    row = {r.id: r for r in d.rows}
    assert (row["uav1"].rms, row["uav1"].max, row["uav1"].arrival_time_error) == (0.3, 0.31, 0.05)
    assert row["uav2"].rms is None
    assert d.tracking_limit == 0.5
    page = page_html(d)
    assert 'class="abort"' in page and "limit 0.5 m" in page and "tracking RMS m" in page


def test_the_3d_view_shows_the_mission_frame_with_up_up(plan: Plan) -> None:
    data = mission_to_dict(plan.mission)
    data["frame"] = "ned"
    for v in data["vehicles"]:
        for key in ("start", "goal"):
            v[key] = [v[key][0], v[key][1], -v[key][2]]
        v["via"] = [[p[0], p[1], -p[2]] for p in v["via"]]
    ned = mission_from_dict(data)
    trajs = {v.id: Trajectory((Segment.straight("tau-h", 0.0, ned.arrival_time, v.start, v.goal, 0.4),)) for v in ned.vehicles}
    d = plan_page_data(Plan(ned, "tau-h", 1, True, "global", trajs, {}), "ned")
    fig = figure_3d(d)
    first = fig.data[0]
    # display (east, north, up) = NED (y, x, -z); the axes keep true scale
    assert np.allclose(first.x, d.path[0][:, 1], atol=1e-5) and np.allclose(first.y, d.path[0][:, 0], atol=1e-5)
    assert np.allclose(first.z, -d.path[0][:, 2], atol=1e-5)
    assert fig.layout.scene.aspectmode == "data"
    assert fig.layout.scene.zaxis.title.text == "up = -z (m)"


def test_ellipsoid_mesh_is_a_closed_unit_sphere() -> None:
    verts, faces = ellipsoid_mesh(8, 3)
    assert np.allclose(np.linalg.norm(verts, axis=1), 1.0)
    # closed surface: every edge is shared by exactly two triangles (Euler: V - E + F = 2)
    edges = {tuple(sorted(e)) for f in faces for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
    assert len(verts) - len(edges) + len(faces) == 2


def test_plot_html_is_one_self_contained_page(plan: Plan, tmp_path: Path) -> None:
    path = tmp_path / "plan.json"
    save_plan(plan, path)
    out = tmp_path / "view.html"
    assert cli.main(["plot", str(path), "-o", str(out)]) == 0
    page = out.read_text()
    # nothing to fetch: no script, stylesheet or image from elsewhere, plotly's JavaScript inline
    assert not re.search(r"""<(script|link|img|iframe)[^>]*(src|href)\s*=""", page)
    assert "Plotly.newPlot" in page and len(page) > 1_000_000
    for vid in ("a", "b", "c"):
        assert f"<td>{vid}</td>" in page
    # the planner stage of each vehicle is in the table
    for vid, stage in plan.metrics["vehicle_stage"].items():
        assert re.search(rf"<td>{vid}</td><td>{re.escape(stage)}</td>", page)
    # the static figure stays a PNG/SVG output
    assert cli.main(["plot", str(path), "-o", str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_an_unsolved_plan_without_metrics_still_has_a_page(tmp_path: Path) -> None:
    plan = dataclasses.replace(straight_plan(), solved=False, stage="")
    d = plan_page_data(plan, "straight")
    assert all(r.stage == "-" for r in d.rows)
