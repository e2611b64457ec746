"""SET_POSITION_TARGET_* type masks per autopilot, and the messages built from a setpoint table."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_tau.flight.setpoints import VehicleSetpoints
from gcs_tau.mavlink.dialect import mavlink
from gcs_tau.mavlink.messages import (
    ACC_IGNORE,
    POS_IGNORE,
    global_int_message,
    local_ned_message,
    mask_uses,
    type_mask,
)


def _table(n: int = 4) -> VehicleSetpoints:
    rng = np.random.default_rng(1)
    return VehicleSetpoints(
        t=np.arange(n) * 0.05, ned=rng.uniform(-50, 50, (n, 3)), vel=rng.uniform(-5, 5, (n, 3)),
        acc=rng.uniform(-2, 2, (n, 3)), yaw=rng.uniform(-3, 3, n), lat=47.39 + rng.uniform(0, 1e-3, n),
        lon=8.54 + rng.uniform(0, 1e-3, n), alt=488.0 + rng.uniform(0, 30, n),
    )


def test_ardupilot_type_masks_match_its_guided_mode_table():
    # "Copter Commands in Guided Mode": 3576 pos, 3527 vel, 3520 pos+vel, 3072 pos+vel+acc (yaw ignored)
    assert type_mask("ardupilot", position=True, velocity=False, acceleration=False, yaw=False) == 3576
    assert type_mask("ardupilot", position=False, velocity=True, acceleration=False, yaw=False) == 3527
    assert type_mask("ardupilot", position=True, velocity=True, acceleration=False, yaw=False) == 3520
    assert type_mask("ardupilot", yaw=False) == 3072
    assert type_mask("ardupilot") == 3072 & ~mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    with pytest.raises(ValueError, match="position\\+acceleration"):
        type_mask("ardupilot", position=True, velocity=False, acceleration=True)
    # GLOBAL_INT drops acceleration
    assert mask_uses(type_mask("ardupilot", "global")) == (True, True, False)
    assert mask_uses(type_mask("px4", "global")) == (True, True, True)
    assert mask_uses(type_mask("px4", position=True, velocity=False, acceleration=True)) == (True, False, True)
    with pytest.raises(ValueError):
        type_mask("inav")
    with pytest.raises(ValueError):
        type_mask("px4", position=False, velocity=False, acceleration=False)


def test_one_ignored_axis_drops_the_whole_group_as_on_arducopter():
    # GCS_Mavlink.cpp: pos_ignore = type_mask & POS_IGNORE (any of the x/y/z bits)
    only_z = mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
    assert mask_uses(only_z) == (False, True, True)
    assert mask_uses(only_z | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE) == (False, True, False)
    assert mask_uses(POS_IGNORE | ACC_IGNORE) == (False, True, False)
    assert mask_uses(0) == (True, True, True)


def test_messages_pack_and_parse_as_mavlink2():
    vs = _table()
    mask = type_mask("ardupilot")
    tx = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx = mavlink.MAVLink(None)
    i = 2
    msg = local_ned_message(vs, i, time_boot_ms=1234, target_system=3, target_component=1, mask=mask)
    buf = msg.pack(tx)
    assert buf[0] == 0xFD  # MAVLink 2 magic
    got = rx.parse_buffer(buf)[0]
    assert (got.target_system, got.coordinate_frame, got.type_mask, got.time_boot_ms) == (3, mavlink.MAV_FRAME_LOCAL_NED, mask, 1234)
    np.testing.assert_allclose([got.x, got.y, got.z], vs.ned[i], atol=1e-4)
    np.testing.assert_allclose([got.vx, got.vy, got.vz], vs.vel[i], atol=1e-5)
    np.testing.assert_allclose([got.afx, got.afy, got.afz], vs.acc[i], atol=1e-5)
    assert got.yaw == pytest.approx(vs.yaw[i], abs=1e-6)
    g = rx.parse_buffer(global_int_message(vs, i, time_boot_ms=5, target_system=3, mask=type_mask("ardupilot", "global")).pack(tx))[0]
    assert g.coordinate_frame == mavlink.MAV_FRAME_GLOBAL_INT
    assert g.lat_int == round(vs.lat[i] * 1e7) and g.lon_int == round(vs.lon[i] * 1e7) and abs(g.alt - vs.alt[i]) < 1e-3
    # time_boot_ms wraps at 2^32 as the uint32 field does
    assert rx.parse_buffer(local_ned_message(vs, 0, time_boot_ms=2**32 + 7, target_system=1, mask=mask).pack(tx))[0].time_boot_ms == 7
