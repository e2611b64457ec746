"""The real fleet's flyability plans depend on (case, method, seed) only (gcs_tau/study/ringplan.py): planned twice
they are the same files, and where the vehicles stand picks one of two fixed plans. Plan-only: nothing is flown."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

METHODS = ("tau-g", "tau-h", "tau-h-pass")


def test_a_campaigns_plans_made_twice_are_the_same_files(tmp_path: Path) -> None:
    from gcs_tau.study.flyrun import flight_folder, real_plans
    from gcs_tau.study.ringplan import nominal_plan_text, text_sha256

    first = real_plans(tmp_path / "a", [0, 5], METHODS, seed=1)  # the campaign's own planning (a niced child process)
    again = real_plans(tmp_path / "b", [0, 5], METHODS, seed=1)
    assert sorted(first) == [(c, m) for c in (0, 5) for m in METHODS]
    for key, text in first.items():
        assert again[key] == text
        a, b = (flight_folder(tmp_path / d, "real", *key) for d in ("a", "b"))
        assert (a / "plan.json").read_bytes() == (b / "plan.json").read_bytes() == text.encode()
        assert (a / "mission.yaml").read_bytes() == (b / "mission.yaml").read_bytes()
    assert nominal_plan_text(5, "tau-h", 1) == first[(5, "tau-h")]  # in this process too
    assert len({text_sha256(t) for t in first.values()}) == len(first)  # every (case, method) its own plan
    assert nominal_plan_text(5, "tau-h", 2) != first[(5, "tau-h")]  # another campaign seed, other cases


def test_where_the_vehicles_stand_picks_one_of_two_fixed_plans() -> None:
    from gcs_tau.study.ringplan import SIDE_LIMIT, fleet_side, nominal_plan_text, plan_for_side, side_grounds

    nominal = nominal_plan_text(2, "tau-h-pass", 1)
    rng = np.random.default_rng(4)
    chosen = {}
    for side in ("ring", "turned"):
        texts = set()
        for _ in range(5):  # landed a few cm to a metre off the points, as after a flight
            off = rng.uniform(-0.7, 0.7, size=(3, 3)) * [1.0, 1.0, 0.0]
            got, worst = fleet_side(list(side_grounds(side) + off))
            assert got == side and worst <= SIDE_LIMIT
            texts.add(plan_for_side(nominal, got))
        assert len(texts) == 1
        chosen[side] = texts.pop()
    assert chosen["ring"] == nominal and chosen["turned"] != nominal
    assert fleet_side(list(side_grounds("ring")[[1, 2, 0]]))[1] > SIDE_LIMIT  # each vehicle on another's point: neither side


def test_the_turned_plan_is_the_nominal_plan_turned_about_the_centre_and_flies(tmp_path: Path) -> None:
    from gcs_tau.planning.flyable import prepare_plan
    from gcs_tau.sitl.ring import CENTRE
    from gcs_tau.study.ringplan import nominal_plan_text, side_grounds, turned_plan_text

    for method in ("tau-g", "tau-h-pass"):
        (tmp_path / "n.json").write_text(nominal_plan_text(1, method, 1))
        (tmp_path / "t.json").write_text(turned_plan_text((tmp_path / "n.json").read_text()))
        n, _, _ = prepare_plan(tmp_path / "n.json")
        t, _, verdict = prepare_plan(tmp_path / "t.json")  # hashes and verification pass: fly accepts it
        assert verdict.ok
        assert np.allclose([v.start for v in t.mission.vehicles], side_grounds("turned") + np.array([0.0, 0.0, 3.0]), atol=1e-3)
        times = np.linspace(0.0, n.mission.arrival_time, 57)
        for vid, tr in n.trajectories.items():
            p, q = tr.state(times)[0], t.trajectories[vid].state(times)[0]
            assert np.allclose(q[:, :2], 2.0 * CENTRE - p[:, :2], atol=1e-9) and np.allclose(q[:, 2], p[:, 2], atol=1e-12)
        assert t.metrics == n.metrics and t.mission.arrival_time == n.mission.arrival_time


def test_a_plan_is_not_turned_out_of_its_geofence() -> None:
    from gcs_tau.study.ringplan import nominal_plan_text, turned_plan_text

    doc = json.loads(nominal_plan_text(0, "tau-h", 1))
    doc["mission"]["geofence"]["max"] = [40.0, 30.0, 12.0]
    with pytest.raises(ValueError, match="not symmetric about the centre"):
        turned_plan_text(json.dumps(doc))
