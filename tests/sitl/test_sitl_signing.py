"""MAVLink 2 signing and who may command: a signed SITL with signed / unsigned / replaying / wrong-key
peers, SETUP_SIGNING, and the ``--allow`` list, with pymavlink's own signing on raw sockets."""

from __future__ import annotations

import hashlib
import time
from collections import deque

import pytest
import pytest_asyncio
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import LOOPBACK, Client, Harness, free_port_block, px4_mode_params

from sitl.access import Access, parse_peer
from sitl.endpoint import Datagram
from sitl.modes import Mode
from sitl.server import Ports, SitlConfig, SitlServer, _has_setpoint, _take_through_setpoint, parse_vehicle_spec
from sitl.signing import signing_timestamp

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(60)]

KEY = hashlib.sha256(b"formation test key").digest()
OTHER_KEY = hashlib.sha256(b"someone else").digest()
FORCE = 21196


def sign(client: Client, key: bytes, link_id: int = 1) -> None:
    """What pymavlink's ``mavutil.setup_signing`` does to a link's MAVLink object."""
    client.mav.signing.secret_key = key
    client.mav.signing.sign_outgoing = True
    client.mav.signing.link_id = link_id
    client.mav.signing.timestamp = signing_timestamp(time.time())


def stranger(h: Harness, sysid: int = 66, compid: int = 1) -> Client:
    """Another peer on its own port, talking to the first vehicle."""
    client = Client(free_port_block(1), sysid, compid)
    client.target = (LOOPBACK, h.vehicle.local_port)
    return client


def verify(packets: list[bytes], key: bytes) -> list:
    """Decode ``packets`` with pymavlink requiring ``key`` (raises on any packet not signed with it)."""
    mav = mavlink.MAVLink(None)
    mav.signing.secret_key = key
    out = []
    for data in packets:
        messages = mav.parse_buffer(data) or []
        out += messages
    return out


async def flying(h: Harness) -> None:
    await h.arm_and_take_off(2.5)
    fw = h.vehicle.firmware
    assert fw.armed and not fw.landed


@pytest_asyncio.fixture
async def signed(harness_factory) -> Harness:
    h = await harness_factory(["quad:a"], signing_key=KEY)
    sign(h.client, KEY)
    return h


async def test_signed_peer_gets_signed_telemetry_and_commands_work(signed: Harness) -> None:
    h = signed
    h.client.heartbeat()
    await h.advance(0.5)
    received = verify(h.client.datagrams, KEY)  # every datagram the vehicle sent is signed with the key
    assert received and all(m.get_signed() for m in received)
    assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED"} <= {m.get_type() for m in received}
    await flying(h)
    stats = h.vehicle.endpoint.stats.signing
    assert stats.accepted > 0 and stats.refused == 0


async def test_unsigned_strangers_commands_and_setpoints_are_ignored_and_counted(signed: Harness) -> None:
    h = signed
    await flying(h)
    fw = h.vehicle.firmware
    mode, altitude = fw.mode, fw.model.position_ned[2]
    evil = stranger(h)
    try:
        evil.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE)  # forced disarm in the air
        evil.command_long(mavlink.MAV_CMD_DO_SET_MODE, *px4_mode_params(4, 6))  # AUTO.LAND
        evil.command_long(mavlink.MAV_CMD_NAV_LAND)
        for _ in range(40):
            evil.attitude_target((1.0, 0.0, 0.0, 0.0), 0.0)
            evil.position_target(0b1101_1111_1000, pos=(0.0, 0.0, 10.0))
        await h.advance(1.0)
        assert fw.armed and not fw.landed and fw.mode is mode and fw.setpoint is None
        assert abs(fw.model.position_ned[2] - altitude) < 0.3
        assert h.vehicle.endpoint.stats.signing.unsigned == 83
        assert h.vehicle.endpoint.stats.rx_bad_packets == 0  # refusals are not garbage
        assert h.vehicle.remote[1] == h.client.port  # the stranger did not divert the telemetry
        evil.pull()
        assert not [m for m in evil.received if m.get_type() == "COMMAND_ACK"]
        assert h.server.refusals()["a"]["unsigned"] == 83
    finally:
        evil.close()


async def test_a_replayed_signed_packet_is_refused(signed: Harness) -> None:
    h = signed
    h.client.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    captured = h.client.mav.signing.timestamp
    arm_bytes = bytes(mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(h.client.mav))
    h.client.mav.seq += 1
    h.client.send_raw(arm_bytes)  # genuine: accepted (an ARM while armed: ACCEPTED)
    await h.advance(0.1)
    assert h.vehicle.firmware.armed and captured > 0
    assert await h.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_ACCEPTED
    assert not h.vehicle.firmware.armed
    replayer = stranger(h)
    try:
        replayer.send_raw(arm_bytes)  # the same bytes again, from anywhere
        h.client.send_raw(arm_bytes)
        await h.advance(0.1)
        assert not h.vehicle.firmware.armed
        assert h.vehicle.endpoint.stats.signing.replayed == 2
    finally:
        replayer.close()


async def test_a_wrong_key_peer_is_refused_and_cannot_lock_out_the_genuine_stream(signed: Harness) -> None:
    h = signed
    forger = stranger(h, sysid=255, compid=190)  # spoofs the genuine peer's identity and link id
    sign(forger, OTHER_KEY, link_id=1)
    forger.mav.signing.timestamp = h.client.mav.signing.timestamp + 10**9  # far in the future
    try:
        forger.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await h.advance(0.1)
        assert not h.vehicle.firmware.armed
        assert h.vehicle.endpoint.stats.signing.bad_signature == 1
        assert await h.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    finally:
        forger.close()


async def test_setup_signing_from_a_signed_peer_changes_the_key(signed: Harness) -> None:
    h = signed
    new_key = hashlib.sha256(b"rotated").digest()
    h.client.send(mavlink.MAVLink_setup_signing_message(1, 1, list(new_key), signing_timestamp(time.time())))
    await h.advance(0.05)
    assert h.vehicle.firmware.access.stats.setup_signing_accepted == 1
    h.client.clear()
    await h.advance(0.2)
    assert verify(h.client.datagrams, new_key)  # telemetry now signed with the new key
    h.client.clear()
    h.client.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # still signed with the old key: refused
    await h.advance(0.1)
    assert not h.vehicle.firmware.armed and not h.client.of_type("COMMAND_ACK")
    assert h.vehicle.endpoint.stats.signing.bad_signature == 1
    sign(h.client, new_key)
    h.client.mav.signing.link_id = 2  # a new stream
    assert await h.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED


async def test_setup_signing_zero_key_is_refused(signed: Harness) -> None:
    h = signed
    h.client.send(mavlink.MAVLink_setup_signing_message(1, 1, [0] * 32, 0))
    await h.advance(0.05)
    assert h.vehicle.firmware.access.stats.setup_signing_refused == 1
    assert h.vehicle.firmware.signing.secret_key == KEY


async def test_setup_signing_without_signing_is_refused(quad: Harness) -> None:
    quad.client.send(mavlink.MAVLink_setup_signing_message(1, 1, list(KEY), 0))
    await quad.advance(0.05)
    assert quad.vehicle.firmware.access.stats.setup_signing_refused == 1
    assert quad.vehicle.firmware.signing is None
    quad.client.clear()
    await quad.advance(0.1)
    assert not any(m.get_signed() for m in quad.client.received)


async def test_allow_list_refuses_a_strangers_forced_disarm_of_a_flying_quad(harness_factory) -> None:
    h = await harness_factory(["quad:a"], allow=(parse_peer("255:190"),))
    await flying(h)
    fw = h.vehicle.firmware
    evil = stranger(h, sysid=66)
    try:
        evil.heartbeat()
        evil.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE)
        evil.command_long(mavlink.MAV_CMD_DO_SET_MODE, *px4_mode_params(4, 6))
        evil.set_param("MPC_LAND_SPEED", 2.0)
        evil.attitude_target((1.0, 0.0, 0.0, 0.0), 0.0)
        evil.send(mavlink.MAVLink_command_int_message(1, 1, 0, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        evil.send(mavlink.MAVLink_set_mode_message(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4 << 16))
        evil.send(mavlink.MAVLink_mission_count_message(1, 1, 3))
        await h.advance(0.5)
        assert fw.armed and not fw.landed and fw.mode is Mode.AUTO_LOITER and fw.setpoint is None
        assert fw.params["MPC_LAND_SPEED"] == pytest.approx(0.7)
        assert fw.access.stats.refused == {"COMMAND_LONG": 2, "PARAM_SET": 1, "SET_ATTITUDE_TARGET": 1,
                                           "COMMAND_INT": 1, "SET_MODE": 1, "MISSION_COUNT": 1}
        assert h.server.refusals()["a"]["not_allowed"] == 7
        assert h.vehicle.remote[1] == h.client.port  # the stranger's heartbeat did not divert the telemetry
        evil.pull()
        assert not [m for m in evil.received if m.get_type() in ("COMMAND_ACK", "PARAM_VALUE")]
        result = await h.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE)  # the allowed peer: obeyed
        assert result == mavlink.MAV_RESULT_ACCEPTED and not fw.armed
    finally:
        evil.close()


async def test_allow_by_system_id_any_component(harness_factory) -> None:
    h = await harness_factory(["quad:a"], allow=(parse_peer("255"),))
    assert await h.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert h.vehicle.firmware.armed


def decoded(sysid: int, message: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    (msg,) = mavlink.MAVLink(None).parse_buffer(message.pack(mavlink.MAVLink(None, sysid, 1)))
    return msg


async def test_network_lockstep_frames_are_paced_by_allowed_setpoints_only() -> None:
    access = Access((parse_peer("255"),))
    setpoint = mavlink.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5)
    strangers = Datagram(("127.0.0.1", 1), (decoded(66, setpoint),))
    ours = Datagram(("127.0.0.1", 2), (decoded(255, setpoint),))
    assert not _has_setpoint(deque([strangers]), access)  # a stranger's setpoint starts no frame
    queue = deque([strangers, ours, strangers])
    assert _has_setpoint(queue, access)
    assert _take_through_setpoint(queue, access) == [strangers, ours] and list(queue) == [strangers]
    assert _has_setpoint(deque([strangers]), Access())  # without an allow list anyone paces


async def test_the_network_lockstep_keepalive_is_signed() -> None:
    server = SitlServer([parse_vehicle_spec("quad:a")], SitlConfig(ports=Ports(remote_base=0, local_base=0),
                                                                   signing_key=KEY))
    first, second = server.vehicles[0].firmware.keepalive(), server.vehicles[0].firmware.keepalive()
    messages = verify(first + second, KEY)
    assert [m.get_type() for m in messages] == ["HEARTBEAT", "SYSTEM_TIME"] * 2
    assert all(m.get_seq() == 0 for m in messages) and first != second  # fresh signatures, sequence 0
