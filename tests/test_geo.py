"""WGS-84 conversions: exact round trips, reference points, frame axes."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_tau.core import geo


def test_reference_points_on_the_ellipsoid():
    np.testing.assert_allclose(geo.geodetic_to_ecef(0.0, 0.0, 0.0), [geo.A, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(geo.geodetic_to_ecef(0.0, 90.0, 100.0), [0.0, geo.A + 100.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(geo.geodetic_to_ecef(90.0, 0.0, 0.0), [0.0, 0.0, geo.B], atol=1e-8)
    lat, _, alt = geo.ecef_to_geodetic([0.0, 0.0, geo.B + 5.0])
    assert abs(lat - 90.0) < 1e-12 and abs(alt - 5.0) < 1e-6


@settings(max_examples=300, deadline=None)
@given(st.floats(-89.99, 89.99), st.floats(-180.0, 180.0), st.floats(-1000.0, 50000.0))
def test_geodetic_ecef_round_trip_is_sub_millimetre(lat, lon, alt):
    la, lo, al = geo.ecef_to_geodetic(geo.geodetic_to_ecef(lat, lon, alt))
    assert abs(la - lat) * 111_320.0 < 1e-4
    assert abs((lo - lon + 180.0) % 360.0 - 180.0) * 111_320.0 * np.cos(np.radians(lat)) < 1e-4
    assert abs(al - alt) < 1e-4


def test_vectorised_shapes_and_local_round_trip():
    origin = (47.397742, 8.545594, 488.0)
    pts = np.random.default_rng(1).uniform(-2000.0, 2000.0, (100, 3))
    for frame in ("enu", "ned"):
        lat, lon, alt = geo.local_to_geodetic(pts, origin, frame)
        assert lat.shape == (100,)
        back = geo.geodetic_to_local(lat, lon, alt, origin, frame)
        np.testing.assert_allclose(back, pts, atol=1e-6)


def test_local_axes_point_east_north_up():
    origin = (-35.363261, 149.165230, 584.0)
    north = geo.geodetic_to_local(origin[0] + 0.001, origin[1], origin[2], origin, "enu")
    east = geo.geodetic_to_local(origin[0], origin[1] + 0.001, origin[2], origin, "enu")
    up = geo.geodetic_to_local(origin[0], origin[1], origin[2] + 10.0, origin, "enu")
    assert north[1] > 100.0 and abs(north[0]) < 1e-6
    assert east[0] > 80.0 and abs(east[1]) < 1e-3
    np.testing.assert_allclose(up, [0.0, 0.0, 10.0], atol=1e-6)
    ned = geo.geodetic_to_local(origin[0] + 0.001, origin[1], origin[2] + 10.0, origin, "ned")
    np.testing.assert_allclose(ned, geo.enu_to_ned(geo.geodetic_to_local(origin[0] + 0.001, origin[1], origin[2] + 10.0, origin, "enu")))
    assert ned[0] > 100.0 and ned[2] < 0.0


def test_affine_map_between_frames_equals_the_ecef_path():
    a = (47.397742, 8.545594, 488.0)
    b = (47.398500, 8.546800, 481.5)
    m, off = geo.local_to_local_affine(a, "enu", b, "ned")
    pts = np.random.default_rng(2).uniform(-500.0, 500.0, (50, 3))
    via_ecef = geo.geodetic_to_local(*geo.local_to_geodetic(pts, a, "enu"), b, "ned")
    np.testing.assert_allclose(pts @ m.T + off, via_ecef, atol=1e-6)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
