"""Vehicle: telemetry decoding, NaN rejection, waiting, link loss, statistics, time sync."""

from __future__ import annotations

import asyncio
import math

import pytest
from link_fake_autopilot import FakeAutopilot
from link_test_helpers import SpawnFake, start_endless_wait
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.quaternion import QuaternionBase

from link import Connection, LandedState, LinkError, LinkTimeout, Vehicle, wait_vehicle

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(20)]

NAN = float("nan")


class ManualClock:
    """Injectable clock, advanced by hand."""

    def __init__(self, now: float = 100.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


async def received(vehicle: Vehicle, fake: FakeAutopilot, message: object) -> None:
    """Send ``message`` from the fake, then wait until the vehicle has processed it (a marker follows it)."""
    fake.send(message)
    marker = f"marker {id(message)}".encode()
    fake.send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_DEBUG, marker))
    await vehicle.connection.wait_message(
        "STATUSTEXT", system_id=fake.system_id, predicate=lambda m: m.text == marker.decode(), timeout=5
    )


async def test_heartbeat_fields(vehicle: Vehicle) -> None:
    heartbeat = vehicle.heartbeat
    assert heartbeat is not None
    assert heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4 and heartbeat.vehicle_type == mavlink.MAV_TYPE_QUADROTOR
    assert vehicle.armed is False and vehicle.mode == "UNKNOWN"  # custom_mode 0 is no PX4 mode


async def test_telemetry_samples_in_si_units_with_both_timestamps(connection: Connection, fake: FakeAutopilot) -> None:
    clock = ManualClock(42.0)
    vehicle = Vehicle(connection, clock=clock)
    q = tuple(QuaternionBase([0.1, -0.2, 1.5]).q)
    fake.send(mavlink.MAVLink_local_position_ned_message(1000, 1.0, 2.0, -3.0, 0.5, 0.0, -0.1))
    fake.send(mavlink.MAVLink_attitude_quaternion_message(1001, *q, 0.01, 0.02, 0.03, [0.0] * 4))
    fake.send(
        mavlink.MAVLink_global_position_int_message(1002, 473977420, 85455940, 488_000, 10_000, 100, -50, 20, 9000)
    )
    fake.send(mavlink.MAVLink_gps_raw_int_message(5_000_000, 3, 473977420, 85455940, 488_000, 120, 65535, 0, 0, 12))
    fake.send(mavlink.MAVLink_sys_status_message(1, 1, 1, 250, 12_600, 1_050, 80, 5, 0, 0, 0, 0, 0))
    fake.send(mavlink.MAVLink_battery_status_message(0, 0, 0, 2500, [4200, 4200, 4200] + [65535] * 7, 1000, -1, -1, 75))
    fake.send(mavlink.MAVLink_home_position_message(473977420, 85455940, 478_000, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0))
    await received(vehicle, fake, mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_IN_AIR))

    position = vehicle.position_ned
    assert position is not None
    assert position.position == (1.0, 2.0, -3.0) and position.velocity == pytest.approx((0.5, 0.0, -0.1))
    assert (position.received_at, position.time_boot_ms, position.source) == (42.0, 1000, "LOCAL_POSITION_NED")
    attitude = vehicle.attitude
    assert attitude is not None
    assert (attitude.roll, attitude.pitch, attitude.yaw) == pytest.approx((0.1, -0.2, 1.5), abs=1e-6)
    assert attitude.quaternion == pytest.approx(q, abs=1e-6) and attitude.body_rates == pytest.approx(
        (0.01, 0.02, 0.03)
    )
    global_position = vehicle.global_position
    assert global_position is not None
    assert global_position.latitude_deg == pytest.approx(47.397742) and global_position.altitude_msl_m == pytest.approx(
        488.0
    )
    assert global_position.relative_altitude_m == pytest.approx(10.0) and global_position.heading_deg == pytest.approx(
        90.0
    )
    assert global_position.velocity_ned == pytest.approx((1.0, -0.5, 0.2))
    gps = vehicle.gps
    assert gps is not None and gps.time_usec == 5_000_000
    assert (gps.fix_type, gps.satellites_visible, gps.epv_m) == (3, 12, None)
    assert gps.eph_m == pytest.approx(1.2)
    sys_status = vehicle.sys_status
    assert sys_status is not None
    assert (sys_status.voltage_v, sys_status.current_a) == pytest.approx((12.6, 10.5))
    assert sys_status.battery_remaining_pct == 80
    battery = vehicle.battery
    assert battery is not None and battery.voltage_v == pytest.approx(12.6) and battery.current_a == pytest.approx(10.0)
    assert battery.remaining_pct == 75
    assert vehicle.home is not None and vehicle.home.altitude_msl_m == pytest.approx(478.0)
    assert vehicle.landed_state is LandedState.IN_AIR


async def test_attitude_from_euler_and_odometry_body_velocity(vehicle: Vehicle, fake: FakeAutopilot) -> None:
    await received(vehicle, fake, mavlink.MAVLink_attitude_message(5, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0))
    assert vehicle.attitude is not None
    assert vehicle.attitude.quaternion == pytest.approx((math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)))
    yaw_east = tuple(QuaternionBase([0.0, 0.0, math.pi / 2]).q)
    odometry = mavlink.MAVLink_odometry_message(
        7_000,
        mavlink.MAV_FRAME_LOCAL_NED,
        mavlink.MAV_FRAME_BODY_FRD,
        1.0,
        2.0,
        3.0,
        list(yaw_east),
        2.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        [NAN] * 21,
        [NAN] * 21,
        0,
        0,
        100,
    )
    await received(vehicle, fake, odometry)
    position = vehicle.position_ned
    assert position is not None and position.source == "ODOMETRY" and position.time_usec == 7_000
    assert position.velocity == pytest.approx((0.0, 2.0, 0.0), abs=1e-6)  # forward while facing east = east


async def test_non_finite_telemetry_is_rejected_and_counted(vehicle: Vehicle, fake: FakeAutopilot) -> None:
    await received(vehicle, fake, mavlink.MAVLink_local_position_ned_message(1, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0))
    good = vehicle.position_ned
    await received(vehicle, fake, mavlink.MAVLink_local_position_ned_message(2, NAN, 1.0, 1.0, 0.0, 0.0, 0.0))
    await received(vehicle, fake, mavlink.MAVLink_attitude_message(3, 0.0, float("inf"), 0.0, 0.0, 0.0, 0.0))
    assert vehicle.position_ned is good
    assert vehicle.attitude is None
    assert vehicle.stats.rejected_non_finite == 2


async def test_wait_for_state_changes(vehicle: Vehicle, fake: FakeAutopilot) -> None:
    fake.send(mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_TAKEOFF))
    await vehicle.wait_landed_state("takeoff", timeout=5)
    fake.send(mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_IN_AIR))
    await vehicle.wait_landed_state(LandedState.IN_AIR, timeout=5)
    fake.custom_mode = 6 << 16
    await vehicle.wait_mode("offboard", timeout=5)
    heartbeat = await vehicle.wait_heartbeat(timeout=5)
    assert heartbeat.mode == "OFFBOARD"


async def test_wait_timeout_names_vehicle_and_condition(vehicle: Vehicle) -> None:
    with pytest.raises(LinkTimeout, match=r"vehicle 1/1: timed out after 0\.05 s waiting for armed") as raised:
        await vehicle.wait_armed(True, timeout=0.05)
    assert isinstance(raised.value, TimeoutError)
    with pytest.raises(LinkTimeout, match="waiting for landed state ON_GROUND"):
        await vehicle.wait_landed_state(1, timeout=0.05)


async def test_predicate_errors_reach_the_waiter(vehicle: Vehicle) -> None:
    calls = 0

    def flaky(_: Vehicle) -> bool:
        nonlocal calls
        calls += 1
        if calls > 1:
            raise ZeroDivisionError("bad predicate")
        return False

    with pytest.raises(ZeroDivisionError):
        await vehicle.wait_for(flaky, timeout=5)


async def test_link_loss_is_detected_when_the_fake_goes_silent(connection: Connection, fake: FakeAutopilot) -> None:
    vehicle = Vehicle(connection, link_timeout_s=0.3)
    await vehicle.wait_for(lambda v: v.link_ok, 5, "link up")
    fake.stop_heartbeat()
    await vehicle.wait_link_lost(timeout=5)
    assert not vehicle.link_ok
    stats = vehicle.stats
    assert stats.link_losses == 1
    assert stats.last_seen_age_s is not None and stats.last_seen_age_s >= 0.3


async def test_link_state_follows_the_injected_clock(connection: Connection, spawn_fake: SpawnFake) -> None:
    clock = ManualClock()
    fake = await spawn_fake(heartbeat_hz=0)
    vehicle = Vehicle(connection, clock=clock, link_timeout_s=1.0)
    assert not vehicle.link_ok
    fake.send(fake.heartbeat_message())
    await vehicle.wait_for(lambda v: v.link_ok, 5, "link up")
    clock.now += 0.99
    assert vehicle.link_ok
    clock.now += 0.02
    await vehicle.wait_link_lost(timeout=5)  # noticed by the watchdog, no message needed


async def test_stats_rate_and_sequence_losses(connection: Connection, fake: FakeAutopilot) -> None:
    clock = ManualClock(10.0)
    vehicle = Vehicle(connection, clock=clock)
    for i in range(10):
        fake.send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_DEBUG, f"{i}".encode()))
    await vehicle.wait_for(lambda v: v.stats.rx_messages >= 10, 5, "ten messages")
    clock.now += 1.0
    assert vehicle.stats.rx_rate_hz >= 10.0
    fake.skip_sequence(3)
    await received(vehicle, fake, mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_DEBUG, b"late"))
    assert vehicle.stats.lost_messages == 3
    assert 0 < vehicle.stats.loss_ratio < 0.5


async def test_timesync_estimates_offset_and_delay(connection: Connection, fake: FakeAutopilot) -> None:
    vehicle = Vehicle(connection)
    assert vehicle.link_delay_estimate_s is None
    vehicle.start_timesync(rate_hz=50)
    vehicle.start_timesync(rate_hz=50)  # idempotent
    await vehicle.wait_for(lambda v: v.clock_offset_s is not None, 5, "TIMESYNC reply")
    expected_offset = -fake._boot_origin  # fake boot clock = local monotonic clock - its start time
    assert vehicle.clock_offset_s == pytest.approx(expected_offset, abs=0.05)
    assert vehicle.round_trip_s is not None and 0 <= vehicle.round_trip_s < 0.5
    boot_ms = fake.boot_time_ns() // 1_000_000
    await received(vehicle, fake, mavlink.MAVLink_attitude_message(boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    delay = vehicle.link_delay_estimate_s
    assert delay is not None and -0.01 < delay < 0.5
    local = vehicle.to_local_time(boot_ms)
    assert local is not None and local == pytest.approx(boot_ms / 1000 - expected_offset, abs=0.05)


async def test_vehicle_answers_timesync_requests(vehicle: Vehicle, fake: FakeAutopilot) -> None:
    fake.send(mavlink.MAVLink_timesync_message(0, 123_456))
    (reply,) = await fake.wait_received("TIMESYNC", predicate=lambda m: m.ts1 == 123_456)
    assert reply.tc1 > 0


async def test_wait_vehicle_picks_the_autopilot_not_a_gcs(connection: Connection, spawn_fake: SpawnFake) -> None:
    gcs = await spawn_fake(system_id=9, autopilot=mavlink.MAV_AUTOPILOT_INVALID, vehicle_type=mavlink.MAV_TYPE_GCS)
    await connection.wait_message("HEARTBEAT", system_id=gcs.system_id, timeout=5)
    await spawn_fake(
        system_id=4, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, vehicle_type=mavlink.MAV_TYPE_GROUND_ROVER
    )
    vehicle = await wait_vehicle(connection, timeout=5, link_timeout_s=2.0)
    assert vehicle.source == (4, 1) and vehicle.link_timeout_s == 2.0
    assert vehicle.hold_mode() == "HOLD"


async def test_mode_helpers_need_a_heartbeat(connection: Connection) -> None:
    vehicle = Vehicle(connection, system_id=77)
    with pytest.raises(LinkError, match="vehicle 77/1: no HEARTBEAT received yet, cannot set a mode"):
        await vehicle.set_mode("GUIDED")
    with pytest.raises(LinkError, match="cannot choose the offboard mode"):
        vehicle.offboard_mode(attitude_control=True)


async def test_vehicle_close_stops_its_work(connection: Connection, fake: FakeAutopilot) -> None:
    vehicle = Vehicle(connection)
    stream = vehicle.stream_attitude(10)
    vehicle.start_timesync()
    waiter = await start_endless_wait(vehicle)
    vehicle.close()
    with pytest.raises(LinkError, match="vehicle 1/1 was closed"):
        await waiter
    assert not stream.running
    count = vehicle.stats.rx_messages
    await connection.wait_message("HEARTBEAT", timeout=5)
    assert vehicle.stats.rx_messages == count
    assert [t.get_name() for t in asyncio.all_tasks() if "1/1" in t.get_name()] == []
