"""Setpoint streams: content, type masks, rate and lifecycle."""

from __future__ import annotations

import asyncio
import math

import pytest
from link_fake_autopilot import FakeAutopilot
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import Connection, Vehicle, VelocityFrame

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(20)]

IGNORE_BODY_RATES = 0b111
IGNORE_POSITION, IGNORE_VELOCITY, IGNORE_ACCELERATION = 0b111, 0b111 << 3, 0b111 << 6
YAW_IGNORE, YAW_RATE_IGNORE = 1024, 2048


async def test_attitude_stream_content_and_time_boot_ms(connection: Connection, fake: FakeAutopilot) -> None:
    vehicle = Vehicle(connection, clock=lambda: 123.456)
    stream = vehicle.stream_attitude(rate_hz=50)
    stream.update((2.0, 0.0, 0.0, 0.0), 0.6)  # normalized before sending
    (first,) = await fake.wait_received("SET_ATTITUDE_TARGET")
    assert first.time_boot_ms == 123456
    assert (first.target_system, first.target_component) == (1, 1)
    assert first.type_mask == IGNORE_BODY_RATES
    assert first.q == pytest.approx([1.0, 0.0, 0.0, 0.0]) and first.thrust == pytest.approx(0.6)

    stream.update((1.0, 0.0, 0.0, 0.0), 0.4, body_rates=(0.1, 0.2, 0.3))
    with_rates = (await fake.wait_received("SET_ATTITUDE_TARGET", predicate=lambda m: m.type_mask == 0))[0]
    assert (with_rates.body_roll_rate, with_rates.body_pitch_rate, with_rates.body_yaw_rate) == pytest.approx(
        (0.1, 0.2, 0.3)
    )


async def test_stream_keeps_its_rate(vehicle: Vehicle, fake: FakeAutopilot) -> None:
    rate_hz, count = 50.0, 20
    loop = asyncio.get_running_loop()
    stream = vehicle.stream_attitude(rate_hz)
    started = loop.time()
    stream.update((1.0, 0.0, 0.0, 0.0), 0.5)
    await fake.wait_received("SET_ATTITUDE_TARGET", count=count)
    elapsed = loop.time() - started
    assert elapsed >= (count - 1) / rate_hz * 0.9  # never faster than the rate
    assert elapsed < 5.0  # generous: a loaded machine may be slower, not flaky
    assert stream.sent_count >= count


async def test_send_now_sends_immediately(vehicle: Vehicle, fake: FakeAutopilot) -> None:
    stream = vehicle.stream_velocity(rate_hz=0.5)
    with pytest.raises(RuntimeError, match="call update"):
        stream.send_now()
    stream.update((1.0, 2.0, -0.5), yaw=0.3)
    for _ in range(4):
        stream.send_now()
    received = await fake.wait_received("SET_POSITION_TARGET_LOCAL_NED", count=4)
    assert stream.sent_count in (4, 5)  # plus at most one background send at 0.5 Hz
    first = received[0]
    assert first.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
    assert first.type_mask == IGNORE_POSITION | IGNORE_ACCELERATION | YAW_RATE_IGNORE
    assert (first.vx, first.vy, first.vz, first.yaw) == pytest.approx((1.0, 2.0, -0.5, 0.3))


async def test_body_frame_velocity_with_yaw_rate(vehicle: Vehicle, fake: FakeAutopilot) -> None:
    stream = vehicle.stream_velocity(20, frame=VelocityFrame.BODY_NED)
    stream.update((0.5, 0.0, 0.0), yaw_rate=0.2)
    (setpoint,) = await fake.wait_received("SET_POSITION_TARGET_LOCAL_NED")
    assert setpoint.coordinate_frame == mavlink.MAV_FRAME_BODY_NED
    assert setpoint.type_mask == IGNORE_POSITION | IGNORE_ACCELERATION | YAW_IGNORE
    assert setpoint.yaw_rate == pytest.approx(0.2)


async def test_position_stream(vehicle: Vehicle, fake: FakeAutopilot) -> None:
    stream = vehicle.stream_position(20)
    stream.update((10.0, -5.0, -20.0))
    (setpoint,) = await fake.wait_received("SET_POSITION_TARGET_LOCAL_NED")
    assert setpoint.type_mask == IGNORE_VELOCITY | IGNORE_ACCELERATION | YAW_IGNORE | YAW_RATE_IGNORE
    assert (setpoint.x, setpoint.y, setpoint.z) == (10.0, -5.0, -20.0)


async def test_invalid_setpoints_are_refused(vehicle: Vehicle) -> None:
    attitude = vehicle.stream_attitude(10)
    with pytest.raises(ValueError, match="cannot be normalized"):
        attitude.update((0.0, 0.0, 0.0, 0.0), 0.5)
    with pytest.raises(ValueError, match="within \\[-1, 1\\]"):
        attitude.update((1.0, 0.0, 0.0, 0.0), 1.5)
    with pytest.raises(ValueError, match="thrust must be finite"):
        attitude.update((1.0, 0.0, 0.0, 0.0), math.nan)
    with pytest.raises(ValueError, match="velocity must be finite"):
        vehicle.stream_velocity(10).update((math.inf, 0.0, 0.0))
    with pytest.raises(ValueError, match="rate must be positive"):
        vehicle.stream_position(0)


async def test_stopped_stream_sends_nothing_more(vehicle: Vehicle, fake: FakeAutopilot) -> None:
    stream = vehicle.stream_attitude(50)
    stream.update((1.0, 0.0, 0.0, 0.0), 0.5)
    await fake.wait_received("SET_ATTITUDE_TARGET", count=3)
    stream.stop()
    stream.stop()
    assert not stream.running
    sent = stream.sent_count
    await vehicle.wait_heartbeat(5)
    await vehicle.wait_heartbeat(5)
    assert stream.sent_count == sent
    with pytest.raises(RuntimeError, match="stopped"):
        stream.update((1.0, 0.0, 0.0, 0.0), 0.5)


async def test_closing_a_vehicle_stops_only_its_own_streams(connection: Connection) -> None:
    first, second = Vehicle(connection, system_id=1), Vehicle(connection, system_id=2)
    first_streams = [first.stream_attitude(10), first.stream_velocity(10)]
    second_stream = second.stream_position(10)
    first.close()
    assert not any(stream.running for stream in first_streams)
    assert second_stream.running
    second.close()
    assert not second_stream.running
