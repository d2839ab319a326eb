"""Connection: transports, demultiplexing, routing, heartbeat, counters, close."""

from __future__ import annotations

import asyncio
import sys

import pytest
from link_fake_autopilot import LOOPBACK, AckScript, FakeAutopilot
from link_test_helpers import SpawnFake, leaked_tasks, start_endless_wait
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import (
    QGC,
    Connection,
    ConnectionClosed,
    Identity,
    LinkTimeout,
    MAVLinkMessage,
    Vehicle,
    open_connection,
    wait_vehicle,
)

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(20)]


def statustext(text: str) -> MAVLinkMessage:
    return mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, text.encode())


async def test_two_systems_on_one_port_are_demultiplexed(connection: Connection, spawn_fake: SpawnFake) -> None:
    first = await spawn_fake(system_id=1)
    second = await spawn_fake(system_id=2, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    vehicle_1, vehicle_2 = Vehicle(connection, 1, 1), Vehicle(connection, 2, 1)
    heartbeat_1, heartbeat_2 = await asyncio.gather(vehicle_1.wait_heartbeat(5), vehicle_2.wait_heartbeat(5))
    assert heartbeat_1.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert heartbeat_2.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

    second.send(mavlink.MAVLink_local_position_ned_message(7, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0))
    await vehicle_2.wait_for(lambda v: v.position_ned is not None, 5, "position")
    assert vehicle_1.position_ned is None
    assert {(1, 1), (2, 1)} <= connection.sources

    connection.send(statustext("only for two"), target=(2, 1))
    connection.send(statustext("for everyone"))
    await second.wait_received("STATUSTEXT", count=2)
    await first.wait_received("STATUSTEXT")
    assert [m.text for m in first.received_of("STATUSTEXT")] == ["for everyone"]


async def test_systems_behind_one_address_share_it(connection: Connection, fake: FakeAutopilot) -> None:
    """As behind mavlink-router: systems 1 and 3 come from the same UDP address."""
    vehicle_3 = Vehicle(connection, 3, 1)
    fake.send(fake.heartbeat_message(), system_id=3)
    await vehicle_3.wait_for(lambda v: v.heartbeat is not None, 5, "HEARTBEAT of system 3")
    connection.send(statustext("to three"), target=(3, 1))
    (received,) = await fake.wait_received("STATUSTEXT")
    assert received.text == "to three"


async def test_udpout_sends_first_and_receives_replies() -> None:
    fake = FakeAutopilot(heartbeat_hz=20)
    _, port = await fake.start_udp(remote=None)  # learns our address from our first packet
    connection = await open_connection(f"udpout://{LOOPBACK}:{port}")
    try:
        connection.start_heartbeat(rate_hz=20)
        connection.start_heartbeat(rate_hz=20)  # idempotent
        heartbeats = await fake.wait_received("HEARTBEAT", count=3)
        assert all(m.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER and m.autopilot == mavlink.MAV_AUTOPILOT_INVALID
                   for m in heartbeats)  # a companion computer's identity by default, not a GCS's
        assert {(m.get_srcSystem(), m.get_srcComponent()) for m in heartbeats} == {(200, 191)}
        assert all(m.get_msgbuf()[0] == mavlink.PROTOCOL_MARKER_V2 for m in heartbeats)  # MAVLink 2 framing
        vehicle = await wait_vehicle(connection, timeout=5)
        assert vehicle.source == (1, 1)
        assert vehicle.heartbeat is not None
    finally:
        await fake.close()
        await connection.close()
    assert leaked_tasks() == []


async def test_tcp_client() -> None:
    fake = FakeAutopilot()
    port = await fake.start_tcp_server()
    connection = await open_connection(f"tcp://{LOOPBACK}:{port}")
    try:
        vehicle = Vehicle(connection)
        await vehicle.wait_heartbeat(5)
        await vehicle.arm()
        await vehicle.wait_armed(True, 5)
        assert connection.stats.bad_bytes == 0
    finally:
        await connection.close()
        await fake.close()
    assert leaked_tasks() == []


async def test_serial_over_a_pseudo_terminal() -> None:
    pytest.importorskip("serial")
    fake = FakeAutopilot()
    device = await fake.start_pty()
    connection = await open_connection(f"serial://{device}:115200")
    try:
        vehicle = Vehicle(connection)
        await vehicle.wait_heartbeat(5)
        assert await vehicle.arm() == 0
        assert connection.local_address is None
    finally:
        await connection.close()
        await fake.close()
    assert leaked_tasks() == []


async def test_serial_without_pyserial_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "serial", None)
    with pytest.raises(ImportError, match=r"pip install 'mavformation\[serial\]'"):
        await open_connection("serial:///dev/does-not-matter:57600")


async def test_bad_url_is_rejected_before_opening() -> None:
    with pytest.raises(ValueError, match="invalid MAVLink URL 'ftp://x:1'"):
        await open_connection("ftp://x:1")


async def test_wait_message_and_its_timeout(connection: Connection, fake: FakeAutopilot) -> None:
    fake.send(statustext("hello"))
    message = await connection.wait_message("STATUSTEXT", system_id=1, predicate=lambda m: m.text == "hello", timeout=5)
    assert message.get_srcSystem() == 1
    with pytest.raises(LinkTimeout, match=r"udpin://127\.0\.0\.1:0: timed out after 0\.05 s waiting for STATUSTEXT"):
        await connection.wait_message("STATUSTEXT", timeout=0.05)


async def test_failing_handler_does_not_stop_the_others(connection: Connection, fake: FakeAutopilot) -> None:
    def broken(message: MAVLinkMessage) -> None:
        raise RuntimeError("handler bug")

    connection.subscribe(broken)
    await connection.wait_message("HEARTBEAT", timeout=5)
    assert connection.stats.handler_errors >= 1


async def test_subscription_filters_and_unsubscribe(connection: Connection, fake: FakeAutopilot) -> None:
    with pytest.raises(ValueError, match="needs a system_id"):
        connection.subscribe(lambda m: None, component_id=1)
    seen: list[str] = []
    subscription = connection.subscribe(lambda m: seen.append(m.get_type()), system_id=1, component_id=1)
    await connection.wait_message("HEARTBEAT", timeout=5)
    subscription.unsubscribe()
    subscription.unsubscribe()
    count = len(seen)
    await connection.wait_message("HEARTBEAT", timeout=5)
    assert count > 0 and len(seen) == count


async def test_counters_and_sequence_gap_losses(connection: Connection, fake: FakeAutopilot) -> None:
    await connection.wait_message("HEARTBEAT", timeout=5)
    fake.skip_sequence(5)
    fake.send(statustext("after a gap"))
    await connection.wait_message("STATUSTEXT", timeout=5)
    stats = connection.stats
    assert stats.lost_by_system == {1: 5}
    assert stats.components[(1, 1)].loss_ratio > 0
    assert stats.rx_messages >= 2 and stats.rx_bytes > 0
    connection.send(statustext("out"))
    await fake.wait_received("STATUSTEXT")
    assert stats.tx_messages == 1 and stats.tx_bytes > 0


async def test_send_without_known_peer_is_dropped_and_counted(connection: Connection) -> None:
    assert connection.send(statustext("nobody listens")) is False
    assert connection.stats.tx_dropped == 1


async def test_close_fails_waiters_cancels_tasks_and_forbids_sending() -> None:
    fake = FakeAutopilot()
    connection = await open_connection(f"udpin://{LOOPBACK}:0")
    await fake.start_udp(remote=connection.local_address)
    vehicle = Vehicle(connection)
    await vehicle.wait_heartbeat(5)
    connection.start_heartbeat()
    vehicle.start_timesync(rate_hz=10)
    vehicle.stream_velocity(20).update((1.0, 0.0, 0.0))

    fake.ack_scripts[mavlink.MAV_CMD_COMPONENT_ARM_DISARM] = AckScript(drop_first=1000)
    command = asyncio.create_task(vehicle.arm())
    await fake.wait_received("COMMAND_LONG")  # the command is now waiting for its ACK
    waiter = await start_endless_wait(vehicle)

    async with connection:
        pass  # leaving the context closes the connection
    with pytest.raises(ConnectionClosed):
        await waiter
    with pytest.raises(ConnectionClosed):
        await command
    await connection.close()  # idempotent
    assert connection.closed
    with pytest.raises(ConnectionClosed):
        connection.send(statustext("too late"))
    await fake.close()
    assert leaked_tasks() == []


async def test_a_connection_speaks_as_its_identity_qgc_for_a_ground_station() -> None:
    fake = FakeAutopilot(heartbeat_hz=20)
    _, port = await fake.start_udp(remote=None)
    connection = await open_connection(f"udpout://{LOOPBACK}:{port}", identity=QGC)
    try:
        connection.start_heartbeat(rate_hz=20)
        heartbeats = await fake.wait_received("HEARTBEAT", count=2)
        ids = {(m.get_srcSystem(), m.get_srcComponent(), m.type) for m in heartbeats}
        assert ids == {(255, 190, mavlink.MAV_TYPE_GCS)}
    finally:
        await fake.close()
        await connection.close()
    with pytest.raises(ValueError, match="source ids"):
        Identity(0, 191)
