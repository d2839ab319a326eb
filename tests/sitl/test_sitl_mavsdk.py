"""MAVSDK (an independent C++ client) against the SITL in real time (with speedup).

MAVSDK listens (``udpin://127.0.0.1:PORT``) on the port a vehicle sends to, as it does for PX4
SITL on 14540; its plugins must discover, read, arm, take off and fly offboard.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import replace

import pytest
from sitl_harness import LOOPBACK, free_port_block, wait_until

from autopilot.mission import load_mission
from autopilot.sitl_specs import sitl_config, vehicle_specs
from sitl.clock import RealTime
from sitl.modes import Mode
from sitl.server import Ports, SitlConfig, SitlServer, parse_vehicle_spec

mavsdk = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync, VelocityBodyYawspeed  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync  # noqa: E402

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(90)]

SPEEDUP = 2.0


@asynccontextmanager
async def real_time_server(specs, config: SitlConfig | None = None) -> AsyncIterator[SitlServer]:
    base = free_port_block(len(specs))
    ports = Ports(remote_base=base, local_base=0, bind_host=LOOPBACK)
    config = replace(config or SitlConfig(), clock=RealTime(SPEEDUP), ports=ports)
    async with SitlServer(specs, config) as server:
        yield server


@asynccontextmanager
async def gcs(ports: list[int]) -> AsyncIterator[Mavsdk]:
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        for port in ports:
            await sdk.add_any_connection(f"udpin://{LOOPBACK}:{port}")
        yield sdk


async def first_value(stream, condition=lambda value: True, timeout: float = 10.0):
    """The first item of a MAVSDK subscription that satisfies ``condition``."""
    async with asyncio.timeout(timeout):
        async for value in stream:
            if condition(value):
                return value


async def autopilots(sdk: Mavsdk, count: int) -> dict[int, object]:
    """Systems with an autopilot by system id, once ``count`` of them are discovered."""
    async with asyncio.timeout(20):
        while True:
            systems = await sdk.get_systems()
            found = {await s.get_system_id(): s for s in systems if await s.has_autopilot()}
            if len(found) >= count:
                return found
            await asyncio.sleep(0.1)


async def test_mavsdk_discovers_reads_arms_takes_off_flies_offboard_and_the_vehicle_fails_safe() -> None:
    async with real_time_server([parse_vehicle_spec("quad:alpha")]) as server:
        vehicle = server.vehicles[0]
        fw = vehicle.firmware
        async with gcs([vehicle.remote[1]]) as sdk:
            system = await sdk.first_autopilot(timeout_s=20.0)
            assert system is not None and await system.get_system_id() == 1
            assert (await system.autopilot_type()).name == "PX4"
            telemetry, action = TelemetryAsync(system), ActionAsync(system)
            offboard, param = OffboardAsync(system), ParamAsync(system)

            position = await first_value(telemetry.subscribe_position(), lambda p: math.isfinite(p.latitude_deg))
            lat, lon, alt = server.config.origin.to_geodetic(vehicle.model.position_ned)
            assert (position.latitude_deg, position.longitude_deg) == pytest.approx((lat, lon), abs=1e-7)
            assert position.absolute_altitude_m == pytest.approx(alt, abs=0.01)
            euler = await first_value(telemetry.subscribe_attitude_euler())
            assert (euler.roll_deg, euler.pitch_deg, euler.yaw_deg) == pytest.approx((0.0, 0.0, 0.0), abs=1e-3)
            assert await first_value(telemetry.subscribe_armed()) is False
            assert await first_value(telemetry.subscribe_flight_mode()) == FlightMode.HOLD
            assert await first_value(telemetry.subscribe_landed_state()) == LandedState.ON_GROUND
            battery = await first_value(telemetry.subscribe_battery(), lambda b: math.isfinite(b.voltage_v))
            assert battery.voltage_v == pytest.approx(fw.battery.voltage_v, abs=0.05)
            assert battery.remaining_percent == pytest.approx(100.0, abs=1.0)
            assert await param.get_param_float("COM_OF_LOSS_T") == pytest.approx(1.0)
            assert await param.get_param_int("COM_OBL_RC_ACT") == 0  # PX4's default
            await param.set_param_int("COM_OBL_RC_ACT", 4)  # offboard loss: land
            assert fw.params["COM_OBL_RC_ACT"] == 4

            await action.arm()
            assert await first_value(telemetry.subscribe_armed(), bool) is True and fw.armed
            await action.takeoff()
            await first_value(telemetry.subscribe_in_air(), bool, timeout=10.0)
            await wait_until(lambda: fw.mode is Mode.AUTO_LOITER, 15.0, "takeoff")
            assert -vehicle.model.position_ned[2] == pytest.approx(2.5, abs=0.2)
            relative = await first_value(telemetry.subscribe_position())
            assert relative.relative_altitude_m == pytest.approx(-vehicle.model.position_ned[2], abs=0.2)

            await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))
            await wait_until(lambda: fw.offboard_ready, 10.0, "setpoint stream")
            await offboard.start()
            assert fw.mode is Mode.OFFBOARD
            assert await first_value(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD)

            z0 = vehicle.model.position_ned[2]
            await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.6))  # more than hover: climbs
            await wait_until(lambda: vehicle.model.position_ned[2] < z0 - 1.0, 10.0, "climb")
            await offboard.set_attitude(Attitude(0.0, -8.0, 0.0, 0.505))  # nose down: north
            await wait_until(lambda: vehicle.model.kinematics().velocity[0] > 0.5, 10.0, "north")
            assert abs(vehicle.model.kinematics().velocity[1]) < 0.1
            await offboard.set_attitude(Attitude(8.0, 0.0, 0.0, 0.505))  # right roll: east
            await wait_until(lambda: vehicle.model.kinematics().velocity[1] > 0.5, 10.0, "east")
            assert fw.mode is Mode.OFFBOARD
        # MAVSDK is gone: its setpoints stop
        await wait_until(lambda: fw.mode is not Mode.OFFBOARD, 10.0, "offboard loss")
        assert 1.0 < server.now_s - fw.last_setpoint_s < 1.5  # COM_OF_LOSS_T (exactly 1 s: the lockstep tests)
        assert fw.mode is Mode.AUTO_LAND
        await wait_until(lambda: not fw.armed, 30.0, "landing and auto-disarm")
        assert fw.landed and vehicle.model.position_ned[2] == 0.0


async def test_mavsdk_flies_four_vehicles_on_four_ports_and_drives_the_rover() -> None:
    mission = load_mission("missions/paper-spiral.toml")
    async with real_time_server(vehicle_specs(mission), sitl_config(mission)) as server:
        quads = [v for v in server.vehicles if v.spec.kind == "quad"]
        (rover,) = [v for v in server.vehicles if v.spec.kind == "rover"]
        async with gcs([v.remote[1] for v in server.vehicles]) as sdk:
            systems = await autopilots(sdk, 4)
            assert sorted(systems) == [1, 2, 3, 4]
            for v in quads:
                await ActionAsync(systems[v.sysid]).arm()
                await ActionAsync(systems[v.sysid]).takeoff()
            rover_system = systems[rover.sysid]
            await ActionAsync(rover_system).arm()
            drive = OffboardAsync(rover_system)
            await drive.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, 0.0, 10.0))
            await wait_until(lambda: rover.firmware.offboard_ready, 10.0, "rover setpoint stream")
            await drive.start()
            await wait_until(lambda: all(v.firmware.mode is Mode.AUTO_LOITER for v in quads), 20.0, "takeoffs")
            for v in quads:
                assert -v.model.position_ned[2] == pytest.approx(2.5, abs=0.2)
            assert (rover.model.speed_ref, rover.model.yaw_rate_ref) == pytest.approx((1.0, math.radians(10.0)))

            def rover_at_speed() -> bool:
                kin = rover.model.kinematics()
                return (abs(math.hypot(*kin.velocity[:2]) - 1.0) < 0.1
                        and abs(kin.body_rates[2] - math.radians(10.0)) < 0.02)

            await wait_until(rover_at_speed, 10.0, "rover at 1 m/s, 10 deg/s")
            assert rover.firmware.mode is Mode.OFFBOARD and rover.model.position_ned[0] > -2.5
