"""MAVSDK-Python's offboard examples against a SITL quad, flown as the examples fly them.

``examples/offboard_attitude.py``, ``offboard_position_ned.py`` and ``offboard_velocity_ned.py``:
connect, wait for the connection (and the position estimates), arm, set ONE initial setpoint,
``offboard.start()`` at once -- PX4 accepts that (its offboard check wants a setpoint younger
than COM_OF_LOSS_T, not a stream of some duration) -- then each setpoint for the example's time
(shortened; the SITL runs at SPEEDUP times real time because MAVSDK lives in wall time), then
``offboard.stop()`` and a landing.  After each of the example's sleeps the vehicle must be doing
what it was told, read from the SITL's telemetry as MAVSDK decoded it: attitude within
ATTITUDE_TOL, position within POSITION_TOL, velocity within VELOCITY_TOL (and yaw within YAW_TOL).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Any

import pytest
from sitl_harness import LOOPBACK, free_port_block

from sitl.clock import RealTime
from sitl.modes import Mode
from sitl.server import Ports, SitlConfig, SitlServer, parse_vehicle_spec

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import (  # noqa: E402
    Attitude,
    OffboardAsync,
    PositionNedYaw,
    VelocityNedYaw,
)
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(45)]

SPEEDUP = 2.0  # simulation seconds per wall-clock second
SETTLE_S = 6.0  # wall seconds a check may wait for the telemetry to show the commanded state
ATTITUDE_TOL_DEG = 2.0
POSITION_TOL_M = 0.3
VELOCITY_TOL_MPS = 0.2
YAW_TOL_DEG = 3.0


@asynccontextmanager
async def example_setup() -> AsyncIterator[tuple[SitlServer, Any]]:
    """A real-time SITL quad on free ports and MAVSDK connected to it as the examples connect."""
    base = free_port_block(1)
    config = SitlConfig(clock=RealTime(SPEEDUP), ports=Ports(remote_base=base, local_base=0, bind_host=LOOPBACK))
    # The examples' System() is a ground station listening where the vehicle sends (PX4: 14540).
    sdk_config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with SitlServer([parse_vehicle_spec("quad:alpha")], config) as server, Mavsdk(sdk_config) as sdk:
        await sdk.add_any_connection(f"udpin://{LOOPBACK}:{server.vehicles[0].remote[1]}")
        drone = await sdk.first_autopilot(timeout_s=20.0)
        assert drone is not None
        yield server, drone


async def first(
    stream: AsyncIterator[Any], condition: Callable[[Any], bool], what: str, timeout: float = SETTLE_S
) -> Any:
    """The first item of a MAVSDK subscription that satisfies ``condition`` (fails after ``timeout``)."""
    last = None
    try:
        async with asyncio.timeout(timeout):
            async for value in stream:
                last = value
                if condition(value):
                    return value
    except TimeoutError:
        pytest.fail(f"{what} not seen within {timeout} s; last: {last}")


def angle_error_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


async def wait_connected(drone: Any, telemetry: TelemetryAsync, position: str) -> None:
    """The examples' "Waiting for drone to connect..." and "... to have a global position estimate"."""
    assert await drone.is_connected()  # (the state stream only reports changes: first_autopilot saw it)
    await first(
        telemetry.subscribe_health(),
        lambda h: getattr(h, position) and h.is_home_position_ok,
        f"health: {position}",
        timeout=20.0,
    )


async def stop_and_land(
    server: SitlServer, offboard: OffboardAsync, action: ActionAsync, telemetry: TelemetryAsync
) -> None:
    fw = server.vehicles[0].firmware
    await offboard.stop()  # the examples' "-- Stopping offboard": MAVSDK switches to HOLD
    assert await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, "HOLD")
    assert fw.mode is Mode.AUTO_LOITER
    if fw.landed:  # the position example's last leg ends on the ground
        return
    await action.land()
    await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.LAND, "LAND")


async def test_offboard_attitude_example() -> None:
    async with example_setup() as (server, drone):
        telemetry, action, offboard = TelemetryAsync(drone), ActionAsync(drone), OffboardAsync(drone)
        assert await drone.is_connected()

        await action.arm()
        await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0))  # the one initial setpoint
        await offboard.start()
        assert server.vehicles[0].firmware.mode is Mode.OFFBOARD

        for roll in (30.0, -30.0, 0.0):  # "-- Roll 30 / -30 / 0 at 60% thrust"
            await offboard.set_attitude(Attitude(roll, 0.0, 0.0, 0.6))
            await asyncio.sleep(1.0)
            euler = await first(
                telemetry.subscribe_attitude_euler(),
                lambda e, r=roll: abs(e.roll_deg - r) < ATTITUDE_TOL_DEG,
                f"roll {roll} deg",
            )
            assert abs(euler.pitch_deg) < ATTITUDE_TOL_DEG and angle_error_deg(euler.yaw_deg, 0.0) < YAW_TOL_DEG
            assert math.degrees(server.vehicles[0].model.kinematics().euler[0]) == pytest.approx(roll, abs=2.0)
        await stop_and_land(server, offboard, action, telemetry)


async def test_offboard_position_ned_example() -> None:
    async with example_setup() as (server, drone):
        telemetry, action, offboard = TelemetryAsync(drone), ActionAsync(drone), OffboardAsync(drone)
        await wait_connected(drone, telemetry, "is_local_position_ok")

        await action.arm()
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, 0.0, 0.0))
        await offboard.start()
        assert server.vehicles[0].firmware.mode is Mode.OFFBOARD

        legs = [(0.0, 0.0, -5.0, 0.0), (5.0, 0.0, -5.0, 90.0), (5.0, 10.0, -5.0, 90.0), (0.0, 10.0, 0.0, 180.0)]
        for north, east, down, yaw in legs:  # the example's legs
            await offboard.set_position_ned(PositionNedYaw(north, east, down, yaw))
            await asyncio.sleep(2.0)

            def reached(pv: Any, target: tuple[float, float, float] = (north, east, down)) -> bool:
                p = pv.position
                return math.dist((p.north_m, p.east_m, p.down_m), target) < POSITION_TOL_M

            await first(telemetry.subscribe_position_velocity_ned(), reached, f"position {north, east, down}")
            await first(
                telemetry.subscribe_attitude_euler(),
                lambda e, y=yaw: angle_error_deg(e.yaw_deg, y) < YAW_TOL_DEG,
                f"yaw {yaw}",
            )
        await stop_and_land(server, offboard, action, telemetry)


async def test_offboard_velocity_ned_example() -> None:
    async with example_setup() as (server, drone):
        telemetry, action, offboard = TelemetryAsync(drone), ActionAsync(drone), OffboardAsync(drone)
        await wait_connected(drone, telemetry, "is_global_position_ok")

        await action.arm()
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await offboard.start()
        assert server.vehicles[0].firmware.mode is Mode.OFFBOARD

        legs = [
            (0.0, 0.0, -2.0, 0.0),
            (2.0, 0.0, 0.0, 90.0),
            (-2.0, 0.0, 0.0, 270.0),
            (0.0, -2.0, 0.0, 90.0),
            (0.0, 2.0, 0.0, 90.0),
            (0.0, 0.0, 0.0, 180.0),
            (0.0, 0.0, 1.0, 0.0),
        ]
        for (vn, ve, vd, yaw), sleep_s in zip(legs, (3.0, 1.0, 1.0, 1.0, 1.0, 0.5, 1.0), strict=True):
            await offboard.set_velocity_ned(VelocityNedYaw(vn, ve, vd, yaw))
            await asyncio.sleep(sleep_s)  # the example's 4 s (2 s), shortened; the climb leaves room to descend

            def flying(pv: Any, target: tuple[float, float, float] = (vn, ve, vd)) -> bool:
                v = pv.velocity
                return math.dist((v.north_m_s, v.east_m_s, v.down_m_s), target) < VELOCITY_TOL_MPS

            await first(telemetry.subscribe_position_velocity_ned(), flying, f"velocity {vn, ve, vd}")
            await first(
                telemetry.subscribe_attitude_euler(),
                lambda e, y=yaw: angle_error_deg(e.yaw_deg, y) < YAW_TOL_DEG,
                f"yaw {yaw}",
            )
            assert not server.vehicles[0].firmware.landed
        await stop_and_land(server, offboard, action, telemetry)
