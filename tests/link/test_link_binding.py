"""Binding a vehicle handle: to the ids, the address and the identity that connected, against strangers.

Every stranger is a second fake autopilot on its own socket (a real attacker on the network), or
raw frames from the vehicle's own socket where the test is about what the vehicle itself may say.
"""

from __future__ import annotations

import asyncio

import pytest
from link_fake_autopilot import FakeAutopilot
from link_test_helpers import SpawnFake
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import Connection, LinkError, Vehicle, wait_vehicle

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(20)]

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def px4_heartbeat(base_mode: int = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode: int = 0) -> object:
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base_mode,
                                             custom_mode, mavlink.MAV_STATE_STANDBY, 3)


async def processed(vehicle: Vehicle, fake: FakeAutopilot) -> None:
    """Until the vehicle has handled everything ``fake`` sent before (a marker from the vehicle's own sender)."""
    marker = f"marker {len(fake.received)} {id(fake)}"
    fake.send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_DEBUG, marker.encode()))
    await vehicle.connection.wait_message("STATUSTEXT", predicate=lambda m: m.text == marker, timeout=5)


async def test_without_a_system_id_a_second_autopilot_makes_the_binding_fail(
        connection: Connection, spawn_fake: SpawnFake) -> None:
    """main adopted whichever autopilot spoke first; now two of them are ambiguous."""
    stranger = await spawn_fake(system_id=7, heartbeat_hz=0)
    fake = await spawn_fake(system_id=1, heartbeat_hz=0)
    binding = asyncio.create_task(wait_vehicle(connection, timeout=5))
    for sender in (stranger, fake, stranger, fake):  # the stranger speaks first
        sender.send(sender.heartbeat_message())
        await connection.wait_message("HEARTBEAT", system_id=sender.system_id, timeout=5)
    with pytest.raises(LinkError, match="cannot tell which one to bind; name the vehicle's system id"):
        await binding


async def test_the_same_ids_from_another_address_make_the_binding_fail(
        connection: Connection, spawn_fake: SpawnFake) -> None:
    impostor = await spawn_fake(system_id=1, heartbeat_hz=0)
    fake = await spawn_fake(system_id=1, heartbeat_hz=0)
    binding = asyncio.create_task(wait_vehicle(connection, system_id=1, timeout=5))
    for sender in (impostor, fake, impostor, fake):
        sender.send(sender.heartbeat_message())
        await connection.wait_message("HEARTBEAT", system_id=1, timeout=5)
    with pytest.raises(LinkError, match="the same ids from elsewhere"):
        await binding


async def test_a_bound_vehicle_ignores_its_ids_from_a_stranger_and_answers_only_its_own_address(
        connection: Connection, spawn_fake: SpawnFake) -> None:
    fake = await spawn_fake(system_id=1)
    vehicle = await wait_vehicle(connection, system_id=1, timeout=5)
    assert vehicle.armed is False
    impostor = await spawn_fake(system_id=1, heartbeat_hz=0)
    for _ in range(50):  # armed, in the air, far away: all with the vehicle's ids
        impostor.send(px4_heartbeat(ARMED, 6 << 16))
        impostor.send(mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_IN_AIR))
        impostor.send(mavlink.MAVLink_local_position_ned_message(1, 100.0, 0.0, -5.0, 0.0, 0.0, 0.0))
    await processed(vehicle, impostor)
    await processed(vehicle, fake)
    assert vehicle.armed is False and vehicle.position_ned is None and vehicle.landed_state is None
    assert vehicle.peer is not None and vehicle.stats.rejected["impostor"] == 151  # and its marker
    stream = vehicle.stream_attitude(50)
    stream.update((1.0, 0.0, 0.0, 0.0), 0.5)
    await vehicle.arm()
    await fake.wait_received("SET_ATTITUDE_TARGET", count=3)
    stream.stop()
    addressed = [m for m in impostor.received if m.get_type() != "HEARTBEAT"]  # our GCS HEARTBEAT goes to all
    assert addressed == []
    assert fake.armed


async def test_heartbeats_of_another_identity_change_nothing(connection: Connection, spawn_fake: SpawnFake) -> None:
    """From the vehicle's own address: MAVLink 1, an ArduPilot submarine, a rover -- all ignored, none raises."""
    fake = await spawn_fake(system_id=1, heartbeat_hz=0)
    for _ in range(2):
        fake.send(fake.heartbeat_message())
    vehicle = await wait_vehicle(connection, system_id=1, timeout=5)
    encoder = mavlink.MAVLink(None, 1, 1)
    submarine = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                  ARMED, 19, mavlink.MAV_STATE_ACTIVE, 3)
    for _ in range(3):
        fake.send_raw(px4_heartbeat(ARMED).pack(encoder, force_mavlink1=True))
        fake.send_raw(submarine.pack(encoder))
        fake.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_PX4, ARMED,
                                                    0, mavlink.MAV_STATE_ACTIVE, 3))
    await processed(vehicle, fake)
    heartbeat = vehicle.heartbeat
    assert heartbeat is not None and heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert heartbeat.vehicle_type == mavlink.MAV_TYPE_QUADROTOR and vehicle.armed is False
    assert vehicle.hold_mode() == "AUTO.LOITER"  # the mode tables of the bound identity
    assert vehicle.stats.rejected["identity"] == 9


async def test_an_arming_change_counts_once_seen_twice_in_a_row(connection: Connection, spawn_fake: SpawnFake) -> None:
    fake = await spawn_fake(system_id=1, heartbeat_hz=0)
    for _ in range(2):
        fake.send(fake.heartbeat_message())
    vehicle = await wait_vehicle(connection, system_id=1, timeout=5)
    fake.send(px4_heartbeat(ARMED))  # one alone, then contradicted: never acted on
    fake.send(fake.heartbeat_message())
    await processed(vehicle, fake)
    assert vehicle.armed is False
    fake.send(px4_heartbeat(ARMED))
    await processed(vehicle, fake)
    assert vehicle.armed is False  # pending
    fake.send(px4_heartbeat(ARMED))
    await processed(vehicle, fake)
    assert vehicle.armed is True
    fake.send(px4_heartbeat(ARMED, 6 << 16))
    await processed(vehicle, fake)
    assert vehicle.mode != "OFFBOARD"
    fake.send(px4_heartbeat(ARMED, 6 << 16))
    await processed(vehicle, fake)
    assert vehicle.mode == "OFFBOARD"
    assert vehicle.stats.rejected["unconfirmed"] == 1  # the lone ARMED one
