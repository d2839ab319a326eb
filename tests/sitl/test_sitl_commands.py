"""COMMAND_LONG / COMMAND_INT behaviour and ACKs: arming, modes, takeoff, land, RTL, refusals (Lockstep)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import POSITION_ONLY, Harness, HarnessFactory, px4_mode_params

from sitl.modes import Mode

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(60)]

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
LAND = mavlink.MAV_CMD_NAV_LAND
RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FORCE = 21196


def altitude(h: Harness) -> float:
    return -h.vehicle.model.position_ned[2]


async def test_arm_and_disarm_on_the_ground(quad: Harness) -> None:
    fw = quad.vehicle.firmware
    assert await quad.command(ARM, 1) == ACCEPTED and fw.armed
    assert await quad.command(ARM, 1) == ACCEPTED and fw.armed  # already armed: nothing to do
    assert await quad.command(ARM, 0) == ACCEPTED and not fw.armed
    assert quad.client.last("STATUSTEXT").text == "Disarmed by external command"


async def test_disarm_in_air_is_refused_unless_forced_and_arming_in_air_too(quad: Harness) -> None:
    await quad.arm_and_take_off(3.0)
    fw = quad.vehicle.firmware
    assert await quad.command(ARM, 0) == DENIED and fw.armed
    assert quad.client.last("STATUSTEXT").text == "Disarming denied: not landed"
    assert await quad.command(ARM, 0, FORCE) == ACCEPTED and not fw.armed
    await quad.advance(0.2)  # falling, motors off
    assert not fw.landed and quad.vehicle.model.kinematics().velocity[2] > 1.0
    assert await quad.command(ARM, 1) == DENIED
    assert quad.client.last("STATUSTEXT").text == "Arming denied: not landed"
    assert await quad.command(ARM, 1, FORCE) == ACCEPTED and fw.armed


async def test_arming_in_offboard_needs_the_offboard_signal(quad: Harness) -> None:
    """OFFBOARD's mode requirement (PX4's offboard check) also gates arming in OFFBOARD."""
    fw = quad.vehicle.firmware
    quad.client.position_target(POSITION_ONLY, pos=(0.0, 0.0, -2.0))
    assert await quad.command(SET_MODE, *px4_mode_params(6)) == ACCEPTED and fw.mode is Mode.OFFBOARD
    fw.intake.estimates.local_position = False  # the position target's estimate is gone: no offboard signal
    assert await quad.command(ARM, 1) == REJECTED and not fw.armed  # (handled before the failsafe's check)
    texts = [m.text for m in quad.client.of_type("STATUSTEXT")]
    assert texts == ["Arming denied: no offboard signal", "Failsafe: offboard signal lost, hold"]
    assert fw.mode is Mode.AUTO_LOITER
    fw.intake.estimates.local_position = True
    quad.client.position_target(POSITION_ONLY, pos=(0.0, 0.0, -2.0))
    assert await quad.command(SET_MODE, *px4_mode_params(6)) == ACCEPTED
    assert await quad.command(ARM, 1) == ACCEPTED and fw.armed and fw.mode is Mode.OFFBOARD


async def test_set_mode_accepts_what_px4_has_here_and_refuses_the_rest(quad: Harness) -> None:
    fw = quad.vehicle.firmware
    assert await quad.command(SET_MODE, *px4_mode_params(3)) == REJECTED  # POSCTL needs an RC
    assert await quad.command(SET_MODE, *px4_mode_params(4, 4)) == REJECTED  # no mission
    assert await quad.command(SET_MODE, *px4_mode_params(4, 2)) == REJECTED  # takeoff: disarmed
    assert await quad.command(SET_MODE, *px4_mode_params(42)) == DENIED  # no such mode
    assert await quad.command(SET_MODE, 0, 4, 3) == DENIED  # no MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert await quad.command(SET_MODE, *px4_mode_params(4, 3)) == ACCEPTED and fw.mode is Mode.AUTO_LOITER
    assert await quad.command(ARM, 1) == ACCEPTED
    assert await quad.command(SET_MODE, *px4_mode_params(4, 2)) == ACCEPTED and fw.mode is Mode.AUTO_TAKEOFF
    await quad.until(lambda: fw.mode is Mode.AUTO_LOITER, 10.0, "takeoff to MIS_TAKEOFF_ALT")
    await quad.advance(2.0)
    assert altitude(quad) == pytest.approx(2.5, abs=0.05)


async def test_takeoff_climbs_to_mis_takeoff_alt_then_holds(quad: Harness) -> None:
    fw = quad.vehicle.firmware
    assert await quad.command(TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == REJECTED  # disarmed
    assert await quad.command(ARM, 1) == ACCEPTED
    assert await quad.command(TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == ACCEPTED
    assert fw.mode is Mode.AUTO_TAKEOFF
    await quad.advance(0.5)
    assert quad.client.last("EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_TAKEOFF
    took = await quad.until(lambda: fw.mode is Mode.AUTO_LOITER, 10.0, "takeoff")
    assert 1.5 < 0.5 + took < 4.0  # 2.5 m at 1.5 m/s plus the slow-down
    await quad.advance(2.0)
    assert altitude(quad) == pytest.approx(2.5, abs=0.05)
    assert quad.client.last("EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_IN_AIR


async def test_takeoff_altitude_from_param7_amsl_or_relative_in_command_int(harness_factory: HarnessFactory) -> None:
    h = await harness_factory(["quad:a", "quad:b"])
    await h.arm_and_take_off(4.0, client=0)  # COMMAND_LONG: param7 AMSL
    assert altitude(h) == pytest.approx(4.0, abs=0.2)
    b = h.clients[1]
    assert await h.command(ARM, 1, client=1) == ACCEPTED
    b.send(mavlink.MAVLink_command_int_message(2, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, TAKEOFF, 0, 0, 0, 0, 0,
                                               math.nan, 0, 0, 3.0))
    await h.server.step()
    assert b.last("COMMAND_ACK").result == ACCEPTED
    fw = h.server.vehicles[1].firmware
    await h.until(lambda: fw.mode is Mode.AUTO_LOITER, 10.0, "takeoff of b")
    await h.advance(2.0)
    assert -h.server.vehicles[1].model.position_ned[2] == pytest.approx(3.0, abs=0.05)


async def test_takeoff_below_mis_takeoff_alt_uses_it_as_px4_does(quad: Harness) -> None:
    fw = quad.vehicle.firmware
    assert await quad.command(ARM, 1) == ACCEPTED
    assert await quad.command(TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 2.0) == ACCEPTED  # 2 m AMSL
    assert quad.client.last("STATUSTEXT").text == "Using minimum takeoff altitude: 2.50 m"
    await quad.until(lambda: fw.mode is Mode.AUTO_LOITER, 10.0, "takeoff")
    await quad.advance(2.0)
    assert altitude(quad) == pytest.approx(2.5, abs=0.05)


async def test_land_descends_at_land_speed_touches_down_and_auto_disarms(quad: Harness) -> None:
    await quad.arm_and_take_off(3.0)
    fw = quad.vehicle.firmware
    assert await quad.command(LAND) == ACCEPTED and fw.mode is Mode.AUTO_LAND
    await quad.advance(1.0)
    start = altitude(quad)
    await quad.advance(1.0)
    assert start - altitude(quad) == pytest.approx(0.7, abs=0.07)  # MPC_LAND_SPEED
    assert quad.client.last("EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_LANDING
    await quad.until(lambda: fw.landed, 10.0, "touchdown")
    landed_at = quad.server.now_s
    assert fw.armed
    await quad.until(lambda: not fw.armed, 5.0, "auto-disarm")
    assert quad.server.now_s - landed_at == pytest.approx(2.0, abs=0.01)  # COM_DISARM_LAND
    assert "auto disarm after landing" in quad.client.last("STATUSTEXT").text
    assert fw.mode is Mode.AUTO_LOITER and altitude(quad) == pytest.approx(0.0, abs=1e-9)
    await quad.advance(0.3)
    assert quad.client.last("EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND


async def test_armed_but_never_taking_off_auto_disarms_after_com_disarm_prflt(quad: Harness) -> None:
    fw = quad.vehicle.firmware
    assert await quad.command(ARM, 1) == ACCEPTED
    took = await quad.until(lambda: not fw.armed, 15.0, "preflight auto-disarm")
    assert took == pytest.approx(10.0, abs=0.01)


async def test_return_to_launch_climbs_returns_and_lands(quad: Harness) -> None:
    quad.client.set_param("RTL_RETURN_ALT", 4.0)
    await quad.arm_and_take_off(2.5)
    fw = quad.vehicle.firmware
    quad.client.set_param("COM_OF_LOSS_T", 30.0)

    def go_east() -> None:
        quad.client.position_target(POSITION_ONLY, pos=(0.0, 8.0, -2.5))

    await quad.stream(go_east, 1.1)
    assert await quad.command(SET_MODE, *px4_mode_params(6)) == ACCEPTED
    await quad.stream(go_east, 5.0)
    assert quad.vehicle.model.position_ned[1] == pytest.approx(8.0, abs=0.3)
    assert await quad.command(RTL) == ACCEPTED and fw.mode is Mode.AUTO_RTL
    peak = 0.0

    def climbing() -> None:
        nonlocal peak
        peak = max(peak, altitude(quad))

    await quad.until(lambda: fw.landed, 30.0, "RTL landing", during=climbing)
    assert peak == pytest.approx(4.0, abs=0.2)
    x, y, _ = quad.vehicle.model.position_ned
    assert math.hypot(x, y) < 0.3
    await quad.until(lambda: not fw.armed, 3.0, "auto-disarm after RTL")


async def test_unknown_and_unsupported_commands_get_unsupported(quad: Harness, rover: Harness) -> None:
    assert await quad.command(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500) == UNSUPPORTED
    assert await quad.command(mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1) == UNSUPPORTED
    assert await rover.command(ARM, 1) == ACCEPTED
    assert await rover.command(TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == UNSUPPORTED
    assert await rover.command(LAND) == UNSUPPORTED


async def test_retransmission_is_acked_again_without_acting_twice(quad: Harness) -> None:
    fw = quad.vehicle.firmware
    assert await quad.command(ARM, 1) == ACCEPTED
    takeoff = (TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    assert await quad.command(*takeoff) == ACCEPTED
    await quad.until(lambda: fw.mode is Mode.AUTO_LOITER, 10.0, "takeoff")
    assert await quad.command(*takeoff, confirmation=1) == ACCEPTED
    assert fw.mode is Mode.AUTO_LOITER and fw.stats.retransmissions == 1
    assert await quad.command(*takeoff, confirmation=0) == ACCEPTED  # a new request: acted on
    assert fw.mode is Mode.AUTO_TAKEOFF


async def test_denied_command_retransmission_gets_the_same_answer(quad: Harness) -> None:
    assert await quad.command(SET_MODE, *px4_mode_params(3)) == REJECTED
    assert await quad.command(SET_MODE, *px4_mode_params(3), confirmation=1) == REJECTED
    assert quad.vehicle.firmware.stats.retransmissions == 1


async def test_commands_for_another_system_are_ignored(quad: Harness) -> None:
    quad.client.clear()
    quad.client.command_long(ARM, 1, target=7)
    await quad.server.step()
    assert quad.client.of_type("COMMAND_ACK") == [] and not quad.vehicle.firmware.armed
    assert quad.vehicle.firmware.stats.foreign == 1


async def test_command_int_is_handled_like_command_long(quad: Harness) -> None:
    quad.client.send(mavlink.MAVLink_command_int_message(1, 1, 0, ARM, 0, 0, 1, 0, 0, 0, 0, 0, 0))
    await quad.server.step()
    ack = quad.client.last("COMMAND_ACK")
    assert (ack.command, ack.result, ack.target_system, ack.target_component) == (ARM, ACCEPTED, 255, 190)
    assert quad.vehicle.firmware.armed
