"""Fixtures shared by the unit tests: the small two-vehicle mission most tests start from."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from gcs_tau.core.mission import Mission
from gcs_tau.core.missionfile import mission_from_dict


@pytest.fixture
def mission_data() -> Callable[..., dict[str, Any]]:
    """``mission_data(**fields)``: mission data as read from YAML, a fresh dict at every call.

    Defaults: vehicle ``a`` flies (0, 0, 5) -> (10, 0, 5) and ``b``, 10 m beside it,
    (0, 10, 5) -> (10, 10, 5), both arriving at 20 s; limits 5 m/s and 2 m/s^2; PAZ
    3 m x 3 m; safe distance 1 m; no origin, no geofence, the default planner settings.
    Keyword arguments replace top-level fields.
    """

    def build(**fields: Any) -> dict[str, Any]:
        data: dict[str, Any] = {
            "name": "t",
            "arrival_time": 20.0,
            "limits": {"vmax": 5.0, "amax": 2.0},
            "paz": {"diameter": 3.0, "height": 3.0},
            "safe_distance": 1.0,
            "vehicles": [
                {"id": "a", "start": [0.0, 0.0, 5.0], "goal": [10.0, 0.0, 5.0]},
                {"id": "b", "start": [0.0, 10.0, 5.0], "goal": [10.0, 10.0, 5.0]},
            ],
        }
        data.update(fields)
        return data

    return build


@pytest.fixture
def make_mission(mission_data: Callable[..., dict[str, Any]]) -> Callable[..., Mission]:
    """``make_mission(**fields)``: :func:`mission_data` validated into a :class:`Mission`."""

    def build(**fields: Any) -> Mission:
        return mission_from_dict(mission_data(**fields))

    return build
