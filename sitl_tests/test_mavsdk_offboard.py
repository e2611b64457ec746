"""MAVSDK (the native ``mavsdk`` 4.x binding, asyncio API) drives the simulated vehicles.

A client no one here wrote connects, reads position and flight mode, arms, takes off,
starts offboard, streams position+velocity setpoints, and the vehicle follows them; for
the ArduPilot (GUIDED) and the PX4 (OFFBOARD) personality.
"""

from __future__ import annotations

import asyncio
import math

import pytest
from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import (
    OffboardAsync,
    PositionNedYaw,
    VelocityNedYaw,
)
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from gcs_tau.mavlink.dialect import mavlink, mavutil
from gcs_tau.sim import VehicleSpawn

SPEEDUP = 2.0  # MAVSDK streams offboard setpoints at 20 Hz wall: 10 Hz on the sim clock
HOME = (47.397742, 8.545594, 488.0)

pytestmark = pytest.mark.timeout(120)


async def _first(gen):
    async for item in gen:
        return item


async def _until(gen, pred, timeout: float):
    async def wait():
        async for item in gen:
            if pred(item):
                return item

    return await asyncio.wait_for(wait(), timeout)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_mavsdk_arms_takes_off_and_flies_offboard(sim_fleet, autopilot):
    fleet = sim_fleet([VehicleSpawn("uav1", 1, *HOME, autopilot)], speedup=SPEEDUP)
    if autopilot == "ardupilot":
        # ArduPilot streams nothing but its HEARTBEAT until asked (as ArduCopter 4.6 SITL) and MAVSDK 4 does not ask:
        # another GCS on the link asks for every stream group, as MAVProxy does (or a vehicle's SRn_ parameters)
        side = mavutil.mavlink_connection(fleet.vehicles[0].connection, source_system=254, source_component=190)
        side.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        side.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_ALL, 5, 1)
        side.close()
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(fleet.vehicles[0].mavsdk_url)
        system = await mavsdk.first_autopilot(timeout_s=15.0)
        assert system is not None
        assert await system.get_system_id() == 1
        assert await system.autopilot_type() == (Autopilot.ARDUPILOT if autopilot == "ardupilot" else Autopilot.PX4)
        telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)

        pos = await asyncio.wait_for(_first(telemetry.subscribe_position()), 10)
        assert pos.latitude_deg == pytest.approx(HOME[0], abs=1e-6)
        assert pos.absolute_altitude_m == pytest.approx(HOME[2], abs=0.05) and abs(pos.relative_altitude_m) < 0.05
        mode = FlightMode(await asyncio.wait_for(_first(telemetry.subscribe_flight_mode()), 10))
        assert mode == (FlightMode.STABILIZED if autopilot == "ardupilot" else FlightMode.HOLD)
        await _until(telemetry.subscribe_health(), lambda h: h.is_armable and h.is_global_position_ok, 15)

        await action.set_takeoff_altitude(5.0)
        await action.arm()
        assert await _until(telemetry.subscribe_armed(), bool, 10)
        await action.takeoff()
        await _until(telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 4.7, 20)

        await offboard.set_position_velocity_ned(PositionNedYaw(0.0, 0.0, -5.0, 0.0), VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await offboard.start()
        assert await offboard.is_active()
        # a straight leg north-east at 1 m/s for 6 sim seconds, then hold at its end
        speed, steps = 1.0, 30
        for k in range(1, steps + 1):
            s = speed * k * 0.2
            await offboard.set_position_velocity_ned(
                PositionNedYaw(s / math.sqrt(2), s / math.sqrt(2), -5.0, 45.0),
                VelocityNedYaw(speed / math.sqrt(2), speed / math.sqrt(2), 0.0, 45.0))
            await asyncio.sleep(0.2 / SPEEDUP)
        end = speed * steps * 0.2 / math.sqrt(2)
        await offboard.set_position_velocity_ned(PositionNedYaw(end, end, -5.0, 45.0), VelocityNedYaw(0.0, 0.0, 0.0, 45.0))
        pv = await _until(telemetry.subscribe_position_velocity_ned(),
                          lambda p: abs(p.position.north_m - end) < 0.2 and abs(p.position.east_m - end) < 0.2, 15)
        assert abs(pv.position.down_m + 5.0) < 0.2
        truth = fleet.stats()["vehicles"][0]
        assert truth["mode"] == ("GUIDED" if autopilot == "ardupilot" else "OFFBOARD")
        assert truth["ned"][0] == pytest.approx(end, abs=0.3) and truth["ned"][1] == pytest.approx(end, abs=0.3)
        assert abs(math.degrees(truth["yaw"]) - 45.0) < 3.0
        await offboard.stop()
        await action.land()
        assert not await _until(telemetry.subscribe_armed(), lambda a: not a, 40)
        assert fleet.stats()["vehicles"][0]["landed"]
