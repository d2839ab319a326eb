"""PX4's offboard contract and setpoints: the offboard signal, physical response, loss failsafes (Lockstep)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import POSITION_YAW, VELOCITY_YAW_RATE, Harness, px4_mode_params

from autopilot.control.rotation import euler_to_quaternion
from sitl.modes import Mode

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(60)]

SET_MODE = mavlink.MAV_CMD_DO_SET_MODE
OFFBOARD = px4_mode_params(6)
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
HOVER = 0.5
RATES_IGNORED = 7
ATTITUDE_IGNORED = 128


def level(h: Harness, thrust: float = HOVER, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0):
    return lambda: h.client.attitude_target(euler_to_quaternion(roll, pitch, yaw), thrust, RATES_IGNORED)


async def start_offboard(h: Harness, send, stream_s: float = 0.1) -> None:
    await h.stream(send, stream_s)
    send()
    assert await h.command(SET_MODE, *OFFBOARD) == ACCEPTED
    assert h.vehicle.firmware.mode is Mode.OFFBOARD


async def test_offboard_needs_one_setpoint_younger_than_com_of_loss_t(quad: Harness) -> None:
    """PX4's offboardCheck: no streaming duration, only a setpoint within COM_OF_LOSS_T (1 s)."""
    assert await quad.command(SET_MODE, *OFFBOARD) == REJECTED  # no setpoint yet
    assert quad.client.last("STATUSTEXT").text == "Switching to Offboard is currently not available"
    level(quad)()  # one setpoint, as MAVSDK's examples send before offboard.start()
    assert await quad.command(SET_MODE, *OFFBOARD) == ACCEPTED
    assert quad.vehicle.firmware.mode is Mode.OFFBOARD


async def test_a_setpoint_older_than_com_of_loss_t_does_not_make_offboard_available(quad: Harness) -> None:
    fw = quad.vehicle.firmware
    level(quad)()
    await quad.server.step()
    await quad.until(lambda: not fw.offboard_ready, 2.0, "the setpoint aging out")
    assert quad.server.now_s - fw.last_setpoint_s == pytest.approx(1.0, abs=1e-6)  # now >= timestamp + COM_OF_LOSS_T
    assert await quad.command(SET_MODE, *OFFBOARD) == REJECTED
    quad.client.set_param("COM_OF_LOSS_T", 30.0)  # PX4 reads the timeout at check time
    await quad.server.step()
    assert fw.offboard_ready
    assert await quad.command(SET_MODE, *OFFBOARD) == ACCEPTED


@pytest.mark.parametrize(("send", "invalid", "allowed"), [
    ("position", "local_position", False), ("position", "local_velocity", True),
    ("velocity", "local_velocity", False), ("velocity", "local_position", True),
    ("attitude", "local_position", True), ("attitude", "local_velocity", True),
])
async def test_offboard_needs_the_estimate_its_setpoint_type_uses(quad: Harness, send: str, invalid: str,
                                                                  allowed: bool) -> None:
    setattr(quad.vehicle.firmware.intake.estimates, invalid, False)
    if send == "position":
        quad.client.position_target(POSITION_YAW, pos=(0.0, 0.0, -2.0))
    elif send == "velocity":
        quad.client.position_target(VELOCITY_YAW_RATE, vel=(0.0, 0.0, 0.0))
    else:
        level(quad)()
    result = await quad.command(SET_MODE, *OFFBOARD)
    assert result == (ACCEPTED if allowed else REJECTED)


async def test_offboard_is_lost_when_the_estimate_its_setpoint_needs_goes_invalid(quad: Harness) -> None:
    await quad.arm_and_take_off(3.0)
    fw = quad.vehicle.firmware

    def hold() -> None:
        quad.client.position_target(POSITION_YAW, pos=(0.0, 0.0, -3.0))

    await start_offboard(quad, hold)
    fw.intake.estimates.local_position = False
    hold()
    await quad.until(lambda: fw.mode is not Mode.OFFBOARD, 0.1, "offboard signal lost")
    assert fw.mode is Mode.AUTO_LOITER  # COM_OBL_RC_ACT 0 (PX4's default): position mode -> hold without RC


async def test_attitude_setpoints_move_the_vehicle_as_commanded(quad: Harness) -> None:
    await quad.arm_and_take_off(5.0)
    model = quad.vehicle.model
    await start_offboard(quad, level(quad))
    z0 = model.position_ned[2]
    await quad.stream(level(quad, thrust=0.6), 1.0)
    assert model.position_ned[2] < z0 - 0.5  # thrust above hover climbs
    x0, y0, _ = model.position_ned
    await quad.stream(level(quad, thrust=HOVER / math.cos(0.15), pitch=-0.15), 1.0)
    assert model.position_ned[0] > x0 + 0.5 and abs(model.position_ned[1] - y0) < 0.1  # nose down: north
    assert quad.client.last("ATTITUDE").pitch == pytest.approx(-0.15, abs=0.01)
    x0, y0, _ = model.position_ned
    await quad.stream(level(quad, thrust=HOVER / math.cos(0.15), roll=0.15), 1.5)
    assert model.position_ned[1] > y0 + 0.5  # right roll: east
    await quad.stream(level(quad, yaw=1.0), 2.0)
    assert 0.5 < quad.client.last("ATTITUDE").yaw < 1.0  # turning towards it (the paper's yaw gains are slow)


async def test_body_rate_setpoints_turn_the_vehicle(quad: Harness) -> None:
    await quad.arm_and_take_off(3.0)
    await start_offboard(quad, level(quad))

    def spin() -> None:
        quad.client.attitude_target((1, 0, 0, 0), HOVER, ATTITUDE_IGNORED, rates=(0.0, 0.0, 0.5))

    await quad.stream(spin, 1.0)
    assert quad.client.last("ATTITUDE").yawspeed == pytest.approx(0.5, abs=0.02)
    assert quad.vehicle.model.yaw == pytest.approx(0.5, abs=0.1)


async def test_position_and_velocity_setpoints_in_local_and_body_frames(quad: Harness) -> None:
    await quad.arm_and_take_off(2.5)
    model = quad.vehicle.model

    def goto() -> None:
        quad.client.position_target(POSITION_YAW, pos=(3.0, -2.0, -4.0), yaw=math.pi / 2)

    await start_offboard(quad, goto)
    await quad.stream(goto, 10.0)  # a raw step, as PX4's default gains settle it (no smoothing in OFFBOARD)
    assert model.position_ned == pytest.approx((3.0, -2.0, -4.0), abs=0.15)
    assert model.yaw == pytest.approx(math.pi / 2, abs=0.02)

    def forward() -> None:  # facing east: body forward is east
        quad.client.position_target(VELOCITY_YAW_RATE, frame=mavlink.MAV_FRAME_BODY_NED, vel=(1.0, 0.0, 0.0))

    await quad.stream(forward, 10.0)  # a velocity step through PX4's velocity PI: ~10 % overshoot, settling slowly
    velocity = model.kinematics().velocity
    assert velocity[1] == pytest.approx(1.0, abs=0.05) and abs(velocity[0]) < 0.05
    lpn = quad.client.last("LOCAL_POSITION_NED")
    assert lpn.vy == pytest.approx(1.0, abs=0.05)


async def test_a_yaw_rate_setpoint_turns_a_quad_while_it_flies_a_velocity(quad: Harness) -> None:
    await quad.arm_and_take_off(2.5)

    def turn() -> None:
        quad.client.position_target(VELOCITY_YAW_RATE, frame=mavlink.MAV_FRAME_BODY_NED, vel=(0.5, 0.0, 0.0),
                                    yaw_rate=0.3)

    await start_offboard(quad, turn)
    yaw0 = quad.vehicle.model.yaw
    await quad.stream(turn, 2.0)
    assert quad.vehicle.model.yaw - yaw0 == pytest.approx(0.6, abs=0.05)
    assert math.hypot(*quad.vehicle.model.kinematics().velocity[:2]) == pytest.approx(0.5, abs=0.05)


async def test_setpoints_with_unknown_frames_or_nothing_set_are_counted_and_dropped(quad: Harness) -> None:
    quad.client.position_target(POSITION_YAW, frame=mavlink.MAV_FRAME_GLOBAL)
    quad.client.position_target(0b1101_1111_1111)
    quad.client.position_target(POSITION_YAW, pos=(math.inf, 0.0, 0.0))
    quad.client.attitude_target((0, 0, 0, 0), HOVER)
    await quad.server.step()
    fw = quad.vehicle.firmware
    assert fw.stats.bad_setpoints == 4 and fw.setpoint is None


async def test_a_forward_only_body_velocity_leaves_the_other_axes_at_zero(quad: Harness) -> None:
    quad.client.position_target(0b1101_1111_0111, frame=mavlink.MAV_FRAME_BODY_NED, vel=(1.0, 0.0, 0.0))  # vx only
    await quad.server.step()
    sp = quad.vehicle.firmware.setpoint
    assert sp.velocity[:2] == pytest.approx((1.0, 0.0)) and math.isnan(sp.velocity[2])
    assert all(math.isnan(c) for c in sp.position)


async def test_offboard_loss_holds_after_com_of_loss_t(quad: Harness) -> None:
    await quad.arm_and_take_off(3.0)
    fw = quad.vehicle.firmware
    await start_offboard(quad, level(quad))
    last_setpoint = quad.server.now_s
    left = await quad.until(lambda: fw.mode is not Mode.OFFBOARD, 3.0, "leaving OFFBOARD")
    assert quad.server.now_s - last_setpoint == pytest.approx(1.0, abs=0.01)  # COM_OF_LOSS_T
    assert left > 0.9 and fw.mode is Mode.AUTO_LOITER and fw.armed
    assert "offboard signal lost" in quad.client.last("STATUSTEXT").text
    z = quad.vehicle.model.position_ned[2]
    await quad.advance(3.0)
    assert quad.vehicle.model.position_ned[2] == pytest.approx(z, abs=0.3)  # holding


async def test_offboard_loss_lands_with_com_obl_rc_act_land_then_auto_disarms(quad: Harness) -> None:
    quad.client.set_param("COM_OBL_RC_ACT", 4.0)
    await quad.arm_and_take_off(2.0)
    fw = quad.vehicle.firmware
    await start_offboard(quad, level(quad))
    await quad.until(lambda: fw.mode is Mode.AUTO_LAND, 2.0, "offboard loss -> land")
    await quad.until(lambda: not fw.armed, 10.0, "landing and auto-disarm")
    assert fw.landed and quad.vehicle.model.position_ned[2] == 0.0


async def test_data_link_loss_failsafe_after_com_dl_loss_t(quad: Harness) -> None:
    quad.client.set_param("NAV_DLL_ACT", 3.0)  # land
    quad.client.set_param("COM_DL_LOSS_T", 5.0)
    quad.client.heartbeat()
    await quad.arm_and_take_off(2.0)
    fw = quad.vehicle.firmware
    assert fw.mode is Mode.AUTO_LOITER
    await quad.stream(quad.client.heartbeat, 6.0, rate_hz=1.0)
    assert fw.mode is Mode.AUTO_LOITER  # heartbeats keep the link
    last_heartbeat = quad.server.now_s - 1.0
    await quad.until(lambda: fw.mode is Mode.AUTO_LAND, 6.0, "data-link-loss failsafe")
    assert quad.server.now_s - last_heartbeat == pytest.approx(5.0, abs=0.01)
    assert "data link lost" in quad.client.last("STATUSTEXT").text


async def test_only_gcs_heartbeats_count_for_the_data_link_as_in_px4(quad: Harness) -> None:
    """PX4's dataLinkCheck watches MAV_TYPE_GCS heartbeats; a companion (ONBOARD_CONTROLLER) is not a GCS."""
    quad.client.set_param("NAV_DLL_ACT", 3.0)  # land
    quad.client.set_param("COM_DL_LOSS_T", 5.0)

    def companion_heartbeat() -> None:
        quad.client.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                           mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    companion_heartbeat()
    await quad.arm_and_take_off(2.0)
    fw = quad.vehicle.firmware
    await quad.stream(companion_heartbeat, 7.0, rate_hz=1.0)
    assert fw.mode is Mode.AUTO_LOITER  # no GCS ever seen: no data link to lose
    quad.client.heartbeat()  # a GCS appears ...
    await quad.stream(companion_heartbeat, 7.0, rate_hz=1.0)  # ... and goes; the companion's beats don't count
    assert fw.mode is Mode.AUTO_LAND
    assert any("data link lost" in m.text for m in quad.client.of_type("STATUSTEXT"))


async def test_rover_drives_forward_velocity_and_yaw_rate(rover: Harness) -> None:
    model = rover.vehicle.model

    def drive() -> None:
        rover.client.position_target(VELOCITY_YAW_RATE, frame=mavlink.MAV_FRAME_BODY_NED, vel=(1.0, 0.0, 0.0),
                                     yaw_rate=0.2)

    assert await rover.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    await start_offboard(rover, drive)
    assert (model.speed_ref, model.yaw_rate_ref) == pytest.approx((1.0, 0.2))
    await rover.stream(drive, 3.0)
    kin = model.kinematics()
    assert math.hypot(*kin.velocity[:2]) == pytest.approx(1.0, abs=0.1)
    assert kin.body_rates[2] == pytest.approx(0.2, abs=0.02)
    assert model.yaw > 0.3 and model.position_ned[0] > 1.5

    def drive_ned() -> None:  # the controlled point's NED velocity, inverted through (70)
        rover.client.position_target(VELOCITY_YAW_RATE, vel=(0.0, 0.5, 0.0))

    await rover.stream(drive_ned, 4.0)
    kin = model.kinematics()
    assert kin.velocity[:2] == pytest.approx((0.0, 0.5), abs=0.05)


async def test_rover_stops_in_hold(rover: Harness) -> None:
    def drive() -> None:
        rover.client.position_target(VELOCITY_YAW_RATE, frame=mavlink.MAV_FRAME_BODY_NED, vel=(1.0, 0.0, 0.0))

    assert await rover.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    await start_offboard(rover, drive)
    await rover.stream(drive, 2.0)
    assert await rover.command(SET_MODE, *px4_mode_params(4, 3)) == ACCEPTED
    await rover.advance(4.0)
    assert rover.vehicle.model.kinematics().velocity[:2] == pytest.approx((0.0, 0.0), abs=0.02)
    assert rover.client.last("EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
