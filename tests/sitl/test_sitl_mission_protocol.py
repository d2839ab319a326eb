"""The MAVLink mission protocol against raw pymavlink (Lockstep): every message gets its reply.

Upload, download, clear, set-current for the mission, fence and rally plan types; the refusals
with PX4's MAV_MISSION_RESULTs; re-requests after a lost item; the protocol timeout.
"""

from __future__ import annotations

from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import Client, Harness

from sitl.commands import CAPABILITIES
from sitl.mission_protocol import PROTOCOL_TIMEOUT_S, RETRY_TIMEOUT_S, State

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(60)]

MISSION, FENCE, RALLY = mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY
REL_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
LAT0, LON0 = 473977420, 85455940  # the SITL's default origin, degE7


def item(
    seq: int,
    command: int = mavlink.MAV_CMD_NAV_WAYPOINT,
    frame: int = REL_INT,
    x: int = LAT0,
    y: int = LON0,
    z: float = 5.0,
    params: tuple[float, float, float, float] = (0.0, 1.0, 0.0, float("nan")),
    mission_type: int = MISSION,
) -> Any:
    return mavlink.MAVLink_mission_item_int_message(1, 1, seq, frame, command, 0, 1, *params, x, y, z, mission_type)


def survey(n: int = 3) -> list[Any]:
    return [item(i, x=LAT0 + 100 * i) for i in range(n)]


def of(client: Client, name: str) -> list[Any]:
    return client.of_type(name)


async def tick(h: Harness, n: int = 1) -> None:
    for _ in range(n):
        await h.server.step()
        h.pull()


async def upload(h: Harness, items: list[Any], mission_type: int = MISSION) -> Any:
    """A well-behaved client's upload; the final MISSION_ACK."""
    c = h.client
    c.clear()
    c.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    for _ in range(200):
        await tick(h)
        acks = of(c, "MISSION_ACK")
        if acks:
            return acks[-1]
        requests = of(c, "MISSION_REQUEST_INT")
        if requests:
            c.clear()
            c.send(items[requests[-1].seq])
    raise AssertionError("upload did not end")


async def download(h: Harness, mission_type: int = MISSION) -> list[Any]:
    c = h.client
    c.clear()
    c.send(mavlink.MAVLink_mission_request_list_message(1, 1, mission_type))
    await tick(h)
    count = of(c, "MISSION_COUNT")
    assert len(count) == 1 and count[0].mission_type == mission_type
    got = []
    for seq in range(count[0].count):
        c.clear()
        c.send(mavlink.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
        await tick(h)
        got.append(of(c, "MISSION_ITEM_INT")[-1])
    c.send(mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type))
    await tick(h)
    return got


def fields(msg: Any) -> tuple[Any, ...]:
    return (
        msg.seq,
        msg.frame,
        msg.command,
        msg.autocontinue,
        msg.param1,
        msg.param2,
        msg.param3,
        msg.x,
        msg.y,
        msg.z,
        msg.mission_type,
    )


async def test_autopilot_version_advertises_the_mission_protocol(quad: Harness) -> None:
    for flag in (
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
        mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    ):
        assert CAPABILITIES & flag
    assert await quad.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    assert quad.client.last("AUTOPILOT_VERSION").capabilities == CAPABILITIES


@pytest.mark.parametrize("mission_type", [MISSION, FENCE, RALLY])
async def test_upload_then_download_returns_the_plan(quad: Harness, mission_type: int) -> None:
    if mission_type == MISSION:
        items = survey(4)
    elif mission_type == FENCE:
        cmd = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
        items = [
            item(i, cmd, x=LAT0 + d[0], y=LON0 + d[1], z=0.0, params=(4.0, 0.0, 0.0, 0.0), mission_type=FENCE)
            for i, d in enumerate([(-500, -500), (-500, 500), (500, 500), (500, -500)])
        ]
        items.append(
            item(
                4,
                mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                x=LAT0 + 300,
                z=0.0,
                params=(5.0, 0.0, 0.0, 0.0),
                mission_type=FENCE,
            )
        )
    else:
        items = [
            item(0, mavlink.MAV_CMD_NAV_RALLY_POINT, x=LAT0 + 200, params=(0.0, 0.0, 0.0, 0.0), mission_type=RALLY)
        ]
    ack = await upload(quad, items, mission_type)
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and ack.mission_type == mission_type
    back = await download(quad, mission_type)
    assert [fields(m) for m in back] == [fields(m) for m in items]
    assert quad.vehicle.firmware.mission.state is State.IDLE


async def test_every_request_gets_its_reply_and_refusals_carry_px4s_result(quad: Harness) -> None:
    c = quad.client
    fw = quad.vehicle.firmware
    # an empty plan: MISSION_COUNT 0, MISSION_CURRENT streams "no mission"
    c.clear()
    c.send(mavlink.MAVLink_mission_request_list_message(1, 1, MISSION))
    await tick(quad)
    assert c.last("MISSION_COUNT").count == 0
    await quad.advance(1.1)
    assert c.last("MISSION_CURRENT").mission_state == mavlink.MISSION_STATE_NO_MISSION
    # a request with no transfer: MISSION_ACK error (PX4 is silent; the protocol page wants an answer)
    c.clear()
    c.send(mavlink.MAVLink_mission_request_int_message(1, 1, 0, MISSION))
    await tick(quad)
    assert c.last("MISSION_ACK").type == mavlink.MAV_MISSION_ERROR
    # too many items for the plan type: NO_SPACE
    c.clear()
    c.send(mavlink.MAVLink_mission_count_message(1, 1, 9, RALLY))
    await tick(quad)
    assert c.last("MISSION_ACK").type == mavlink.MAV_MISSION_NO_SPACE and c.last("MISSION_ACK").mission_type == RALLY
    # an unknown plan type
    c.clear()
    c.send(mavlink.MAVLink_mission_count_message(1, 1, 1, 7))
    await tick(quad)
    assert c.last("MISSION_ACK").type == mavlink.MAV_MISSION_UNSUPPORTED
    # an unsupported frame, an unsupported command, a fence item in a mission, a too-small polygon
    for bad, result, kind in [
        (item(0, frame=mavlink.MAV_FRAME_LOCAL_NED), mavlink.MAV_MISSION_UNSUPPORTED_FRAME, MISSION),
        (
            item(0, mavlink.MAV_CMD_DO_SET_SERVO, frame=mavlink.MAV_FRAME_MISSION),
            mavlink.MAV_MISSION_UNSUPPORTED,
            MISSION,
        ),
        (
            item(0, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, params=(5.0, 0, 0, 0)),
            mavlink.MAV_MISSION_ERROR,
            MISSION,
        ),
        (
            item(0, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, params=(2.0, 0, 0, 0), mission_type=FENCE),
            mavlink.MAV_MISSION_ERROR,
            FENCE,
        ),
        (item(0, mission_type=RALLY), mavlink.MAV_MISSION_UNSUPPORTED, RALLY),
    ]:
        ack = await upload(quad, [bad, bad], kind)
        assert (ack.type, ack.mission_type) == (result, kind), bad
        assert fw.mission.state is State.IDLE
    assert fw.mission.plans[MISSION] == []  # a refused upload leaves the stored plan alone
    # an item of another plan type during an upload: MAV_MISSION_ERROR
    c.clear()
    c.send(mavlink.MAVLink_mission_count_message(1, 1, 2, MISSION))
    await tick(quad)
    c.send(item(0, mission_type=FENCE))
    await tick(quad)
    assert c.last("MISSION_ACK").type == mavlink.MAV_MISSION_ERROR
    c.send(mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, MISSION))
    await tick(quad)
    assert fw.mission.state is State.IDLE
    # an item with no upload: MAV_MISSION_ERROR
    c.clear()
    c.send(item(5))
    await tick(quad)
    assert c.last("MISSION_ACK").type == mavlink.MAV_MISSION_ERROR
    # partial upload: unsupported (PX4 does not implement it)
    c.clear()
    c.send(mavlink.MAVLink_mission_write_partial_list_message(1, 1, 0, 1, MISSION))
    await tick(quad)
    assert c.last("MISSION_ACK").type == mavlink.MAV_MISSION_UNSUPPORTED


async def test_download_out_of_range_request_and_clear(quad: Harness) -> None:
    c = quad.client
    fw = quad.vehicle.firmware
    assert (await upload(quad, survey(3))).type == mavlink.MAV_MISSION_ACCEPTED
    c.clear()
    c.send(mavlink.MAVLink_mission_request_list_message(1, 1, MISSION))
    await tick(quad)
    assert c.last("MISSION_COUNT").count == 3
    c.send(mavlink.MAVLink_mission_request_int_message(1, 1, 0, MISSION))
    await tick(quad)
    c.send(mavlink.MAVLink_mission_request_int_message(1, 1, 0, MISSION))  # the same again: answered again
    await tick(quad)
    assert [m.seq for m in of(c, "MISSION_ITEM_INT")] == [0, 0]
    c.clear()
    c.send(mavlink.MAVLink_mission_request_int_message(1, 1, 7, MISSION))  # out of range: the download ends
    await tick(quad)
    assert c.last("MISSION_ACK").type == mavlink.MAV_MISSION_ERROR and fw.mission.state is State.IDLE
    assert "Req. WP was unexpected" in c.last("STATUSTEXT").text
    # legacy MISSION_REQUEST is answered with a (float) MISSION_ITEM, as PX4 does
    c.clear()
    c.send(mavlink.MAVLink_mission_request_list_message(1, 1, MISSION))
    await tick(quad)
    c.send(mavlink.MAVLink_mission_request_message(1, 1, 0, MISSION))
    await tick(quad)
    legacy = c.last("MISSION_ITEM")
    assert legacy.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT and legacy.x == pytest.approx(LAT0 * 1e-7)
    c.send(mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_ACCEPTED, MISSION))
    await tick(quad)
    # MISSION_SET_CURRENT -> MISSION_CURRENT; out of the list -> STATUSTEXT
    c.clear()
    c.send(mavlink.MAVLink_mission_set_current_message(1, 1, 2))
    await tick(quad)
    assert c.last("MISSION_CURRENT").seq == 2 and c.last("MISSION_CURRENT").total == 3
    c.clear()
    c.send(mavlink.MAVLink_mission_set_current_message(1, 1, 9))
    await tick(quad)
    assert c.last("STATUSTEXT").text == "WPM: WP CURR CMD: Not in list" and fw.mission.current_seq == 2
    assert await quad.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert fw.mission.current_seq == 1
    assert await quad.command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 5) == mavlink.MAV_RESULT_DENIED
    # clear: MISSION_ACK accepted, the plan is gone
    c.clear()
    c.send(mavlink.MAVLink_mission_clear_all_message(1, 1, MISSION))
    await tick(quad)
    assert c.last("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED and fw.mission.plans[MISSION] == []
    c.clear()
    c.send(mavlink.MAVLink_mission_clear_all_message(1, 1, mavlink.MAV_MISSION_TYPE_ALL))
    await tick(quad)
    assert c.last("MISSION_ACK").mission_type == mavlink.MAV_MISSION_TYPE_ALL


async def test_a_lost_item_is_requested_again_and_a_silent_client_times_out(quad: Harness) -> None:
    c = quad.client
    fw = quad.vehicle.firmware
    items = survey(3)
    c.clear()
    c.send(mavlink.MAVLink_mission_count_message(1, 1, 3, MISSION))
    await tick(quad)
    assert [r.seq for r in of(c, "MISSION_REQUEST_INT")] == [0]
    c.send(items[0])
    await tick(quad)
    assert of(c, "MISSION_REQUEST_INT")[-1].seq == 1
    c.clear()  # the client "drops" the request for item 1: the vehicle asks again after the retry timeout
    await quad.advance(RETRY_TIMEOUT_S + 0.1)
    again = [r.seq for r in of(c, "MISSION_REQUEST_INT")]
    assert again and set(again) == {1} and fw.mission.rerequests >= 1
    c.send(items[2])  # out of sequence: ignored, item 1 is still wanted
    await tick(quad)
    assert fw.mission.state is State.GETLIST and of(c, "MISSION_ACK") == []
    c.send(items[1])
    await tick(quad)
    c.send(items[2])
    await tick(quad)
    assert c.last("MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED and len(fw.mission.plans[MISSION]) == 3
    # a client that goes silent mid-upload: after the protocol timeout the transfer ends, with no ACK (PX4)
    c.clear()
    c.send(mavlink.MAVLink_mission_count_message(1, 1, 2, MISSION))
    await tick(quad)
    await quad.advance(PROTOCOL_TIMEOUT_S + 0.5)
    assert fw.mission.state is State.IDLE and fw.mission.timeouts == 1
    assert of(c, "MISSION_ACK") == [] and any(s.text == "Operation timeout" for s in of(c, "STATUSTEXT"))
    assert len(fw.mission.plans[MISSION]) == 3  # the old plan stays
