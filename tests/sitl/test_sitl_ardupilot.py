"""The ArduPilot personality (sitl.ardupilot) with raw pymavlink: identity, modes, arming, GUIDED targets, failsafe."""

from __future__ import annotations

import math

import pytest
import pytest_asyncio
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.params import GAIN_SETS
from autopilot.control.rotation import euler_to_quaternion
from sitl.config import DisturbanceConfig, VehicleSpec
from sitl.modes import Mode

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(60)]

COPTER = mavutil.mode_mapping_byname(mavlink.MAV_TYPE_QUADROTOR)
ROVER = mavutil.mode_mapping_byname(mavlink.MAV_TYPE_GROUND_ROVER)
CUSTOM = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
CALM = DisturbanceConfig(paper=False)  # no paper disturbance, tuned gains: the figures are the guided modes' own
LEVEL_Q = (1.0, 0.0, 0.0, 0.0)
ATTITUDE_AND_THRUST = 0b0000_0111  # body rates ignored


@pytest_asyncio.fixture
async def copter(harness_factory):
    return await harness_factory([VehicleSpec("a", "quad", firmware="ardupilot")], disturbance=CALM,
                                 gains=GAIN_SETS["tuned"])


async def set_mode(h, name: str) -> int:
    return await h.command(mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, float(COPTER[name]))


async def arm(h) -> int:
    return await h.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)


async def test_heartbeat_is_arducopters_with_its_mode_numbers(copter) -> None:
    await copter.advance(1.1)
    hb = copter.client.last("HEARTBEAT")
    assert (hb.autopilot, hb.type) == (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_QUADROTOR)
    assert mavutil.mode_string_v10(hb) == "STABILIZE" and hb.custom_mode == 0
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    for name in ("GUIDED", "GUIDED_NOGPS", "BRAKE", "LOITER", "ALT_HOLD", "POSHOLD", "LAND", "RTL"):
        assert await set_mode(copter, name) == mavlink.MAV_RESULT_ACCEPTED, name
        copter.client.clear()
        await copter.advance(1.0)
        hb = copter.client.last("HEARTBEAT")
        assert hb.custom_mode == COPTER[name] and mavutil.mode_string_v10(hb) == name
        guided_flag = bool(hb.base_mode & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED)
        assert guided_flag == (name in ("GUIDED", "BRAKE", "LOITER", "POSHOLD", "RTL")), name
    assert await set_mode(copter, "FLIP") == mavlink.MAV_RESULT_FAILED  # not emulated
    copter.client.clear()
    copter.client.send(mavlink.MAVLink_set_mode_message(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER["BRAKE"]))
    await copter.advance(0.01)  # the SET_MODE message: acted on, ACKed as ArduPilot does (command = its id, 11)
    assert copter.vehicle.firmware.ap_mode == COPTER["BRAKE"]
    ack = copter.client.last("COMMAND_ACK")
    assert (ack.command, ack.result) == (mavlink.MAVLINK_MSG_ID_SET_MODE, mavlink.MAV_RESULT_ACCEPTED)
    assert await copter.command(mavlink.MAV_CMD_DO_SET_MODE, 0.0, 4.0) == mavlink.MAV_RESULT_FAILED


async def test_rover_heartbeat_and_modes(harness_factory) -> None:
    h = await harness_factory([VehicleSpec("r", "rover", firmware="ardupilot")])
    await h.advance(1.1)
    hb = h.client.last("HEARTBEAT")
    assert (hb.autopilot, hb.type) == (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_GROUND_ROVER)
    assert mavutil.mode_string_v10(hb) == "MANUAL"
    assert await h.command(mavlink.MAV_CMD_DO_SET_MODE, CUSTOM, float(ROVER["GUIDED"])) == mavlink.MAV_RESULT_ACCEPTED
    assert await arm(h) == mavlink.MAV_RESULT_ACCEPTED
    forward = 0b0000_0101_1100_0111  # vx, vy, vz, yaw rate
    await h.stream(lambda: h.client.position_target(forward, mavlink.MAV_FRAME_BODY_NED, vel=(1.0, 0.0, 0.0)), 3.0)
    x_moving = h.vehicle.model.position_ned[0]
    assert x_moving > 1.5
    await h.advance(5.0)  # no setpoints: the rover stops after 3 s
    assert h.vehicle.model.kinematics().velocity[0] == pytest.approx(0.0, abs=0.05)


async def test_parameters_are_ardupilots_sent_as_a_float_cast(copter) -> None:
    c = copter.client
    for name, value in (("GUID_OPTIONS", 0.0), ("GUID_TIMEOUT", 3.0), ("FS_GCS_ENABLE", 0.0), ("SYSID_MYGCS", 255.0),
                        ("SYSID_THISMAV", 1.0), ("DISARM_DELAY", 10.0), ("WPNAV_SPEED_UP", 250.0)):
        c.clear()
        c.send(mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
        await copter.advance(0.01)
        assert c.last("PARAM_VALUE").param_value == value, name
    c.clear()
    c.send(mavlink.MAVLink_param_request_read_message(1, 1, b"ANGLE_MAX", -1))
    await copter.advance(0.01)
    assert c.last("PARAM_VALUE").param_type == mavlink.MAV_PARAM_TYPE_INT16
    c.clear()
    c.send(mavlink.MAVLink_param_request_read_message(1, 1, b"MPC_THR_HOVER", -1))  # PX4 names are not there
    await copter.advance(0.01)
    assert c.of_type("PARAM_VALUE") == []
    c.set_param("GUID_OPTIONS", 8.0, mavlink.MAV_PARAM_TYPE_INT32)  # ArduPilot: the int as a float
    await copter.advance(0.01)
    assert copter.vehicle.firmware.params["GUID_OPTIONS"] == 8.0


async def test_arming_as_arducopter(copter) -> None:
    assert await set_mode(copter, "LAND") == mavlink.MAV_RESULT_ACCEPTED
    assert await arm(copter) == mavlink.MAV_RESULT_FAILED
    assert any(b"Mode not armable" in m.text.encode() for m in copter.client.of_type("STATUSTEXT"))
    assert await set_mode(copter, "BRAKE") == mavlink.MAV_RESULT_ACCEPTED
    assert await arm(copter) == mavlink.MAV_RESULT_FAILED
    assert await set_mode(copter, "GUIDED_NOGPS") == mavlink.MAV_RESULT_ACCEPTED
    assert await arm(copter) == mavlink.MAV_RESULT_ACCEPTED  # GUIDED(_NOGPS) allows arming from a GCS
    await copter.advance(11.0)  # DISARM_DELAY 10 s on the ground
    assert not copter.vehicle.firmware.armed


async def test_takeoff_in_guided_then_position_target(copter) -> None:
    fw = copter.vehicle.firmware
    assert await copter.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == mavlink.MAV_RESULT_FAILED
    assert await set_mode(copter, "GUIDED") == mavlink.MAV_RESULT_ACCEPTED
    assert await arm(copter) == mavlink.MAV_RESULT_ACCEPTED
    assert await copter.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == mavlink.MAV_RESULT_ACCEPTED
    await copter.until(lambda: fw.model.position_ned[2] < -4.9, 10.0, "5 m")
    await copter.advance(3.0)
    assert fw.model.position_ned[2] == pytest.approx(-5.0, abs=0.2)
    position_yaw = 0b1001_1111_1000
    await copter.stream(lambda: copter.client.position_target(position_yaw, pos=(3.0, 0.0, -5.0)), 15.0)
    assert fw.model.position_ned[0] == pytest.approx(3.0, abs=0.2)
    assert await arm(copter) == mavlink.MAV_RESULT_ACCEPTED  # already armed
    assert await copter.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0) == mavlink.MAV_RESULT_FAILED  # in the air
    assert await copter.command(mavlink.MAV_CMD_NAV_LAND) == mavlink.MAV_RESULT_ACCEPTED
    assert fw.ap_mode == COPTER["LAND"] and fw.mode is Mode.AUTO_LAND


async def _climb_after(copter, thrust: float, seconds: float) -> float:
    """Altitude gained streaming a level attitude target with ``thrust`` in GUIDED_NOGPS from 3 m up."""
    fw = copter.vehicle.firmware
    assert await set_mode(copter, "GUIDED") == mavlink.MAV_RESULT_ACCEPTED
    assert await arm(copter) == mavlink.MAV_RESULT_ACCEPTED
    assert await copter.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == mavlink.MAV_RESULT_ACCEPTED
    await copter.until(lambda: fw.model.position_ned[2] < -2.95, 10.0, "3 m")
    await copter.advance(2.0)
    assert await set_mode(copter, "GUIDED_NOGPS") == mavlink.MAV_RESULT_ACCEPTED
    start = -fw.model.position_ned[2]
    await copter.stream(lambda: copter.client.attitude_target(LEVEL_Q, thrust, ATTITUDE_AND_THRUST), seconds)
    return -fw.model.position_ned[2] - start


async def test_thrust_is_a_climb_rate_by_default(copter) -> None:
    gained = await _climb_after(copter, 0.75, 2.0)  # 0.75 -> half WPNAV_SPEED_UP up: 1.25 m/s
    assert gained == pytest.approx(2.5, abs=0.5)
    assert copter.vehicle.model.kinematics().velocity[2] == pytest.approx(-1.25, abs=0.1)
    assert abs(await _climb_after_hold(copter, 0.5)) < 0.1  # 0.5: hold the altitude
    assert await _climb_after_hold(copter, 0.0) == pytest.approx(-3.0, abs=0.5)  # 0: WPNAV_SPEED_DN down


async def _climb_after_hold(copter, thrust: float) -> float:
    fw = copter.vehicle.firmware
    start = -fw.model.position_ned[2]
    await copter.stream(lambda: copter.client.attitude_target(LEVEL_Q, thrust, ATTITUDE_AND_THRUST), 2.0)
    return -fw.model.position_ned[2] - start


async def test_guid_options_bit_3_makes_thrust_thrust(copter) -> None:
    fw = copter.vehicle.firmware
    fw.params.set("GUID_OPTIONS", 8)
    hover = fw.params["MOT_THST_HOVER"]
    gained = await _climb_after(copter, hover, 2.0)  # the hover thrust: no climb
    assert abs(gained) < 0.3
    gained = await _climb_after_hold(copter, 0.75)  # 1.5 x hover: 0.5 g upward, ~10 m in 2 s (climb rate: 2.5 m)
    assert gained > 6.0


async def test_guid_timeout_levels_and_holds_altitude(copter) -> None:
    fw = copter.vehicle.firmware
    fw.params.set("GUID_TIMEOUT", 1.0)
    tilted = euler_to_quaternion(0.2, 0.0, 0.0)
    await _climb_after(copter, 0.5, 0.5)
    await copter.stream(lambda: copter.client.attitude_target(tilted, 0.5, ATTITUDE_AND_THRUST), 0.5)
    assert fw.model.kinematics().euler[0] > 0.1
    altitude = -fw.model.position_ned[2]
    await copter.advance(1.6)  # no targets for longer than GUID_TIMEOUT: level, zero climb rate
    k = fw.model.kinematics()
    assert abs(k.euler[0]) < 0.03 and abs(k.velocity[2]) < 0.2
    assert -k.position[2] == pytest.approx(altitude, abs=0.5)


async def test_gcs_failsafe_watches_sysid_mygcs(copter) -> None:
    fw = copter.vehicle.firmware
    fw.params.set("FS_GCS_ENABLE", 5)  # land
    fw.params.set("SYSID_MYGCS", 255)
    assert await set_mode(copter, "GUIDED") == mavlink.MAV_RESULT_ACCEPTED
    assert await arm(copter) == mavlink.MAV_RESULT_ACCEPTED
    assert await copter.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 4.0) == mavlink.MAV_RESULT_ACCEPTED
    await copter.stream(copter.client.heartbeat, 8.0, rate_hz=1.0)
    assert fw.ap_mode == COPTER["GUIDED"] and not fw.landed
    await copter.advance(5.5)  # FS_GCS_TIMEOUT 5 s
    assert fw.ap_mode == COPTER["LAND"]
    assert any("GCS Failsafe" in m.text for m in copter.client.of_type("STATUSTEXT"))


async def test_lockstep_runs_repeat_bit_for_bit(harness_factory) -> None:
    states = []
    for _ in range(2):
        h = await harness_factory([VehicleSpec("a", "quad", firmware="ardupilot")], disturbance=CALM,
                                  gains=GAIN_SETS["tuned"])
        await _climb_after(h, 0.7, 1.0)
        states.append(h.vehicle.model.x.tolist())
    assert states[0] == states[1]


async def test_mode_numbers_are_pymavlinks() -> None:
    from sitl.ardupilot.modes import COPTER_MODES, ROVER_MODES
    assert COPTER_MODES["GUIDED_NOGPS"] == 20 and COPTER_MODES["BRAKE"] == 17 and ROVER_MODES["GUIDED"] == 15
    assert math.isfinite(COPTER_MODES["LAND"])


async def test_land_descends_fast_high_up_then_at_land_speed(copter) -> None:
    fw = copter.vehicle.firmware
    assert await set_mode(copter, "GUIDED") == mavlink.MAV_RESULT_ACCEPTED
    assert await arm(copter) == mavlink.MAV_RESULT_ACCEPTED
    assert await copter.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 16.0) == mavlink.MAV_RESULT_ACCEPTED
    await copter.until(lambda: fw.model.position_ned[2] < -15.9, 20.0, "16 m")
    assert await set_mode(copter, "LAND") == mavlink.MAV_RESULT_ACCEPTED
    await copter.until(lambda: fw.model.position_ned[2] > -12.0, 6.0, "12 m")
    assert fw.model.kinematics().velocity[2] == pytest.approx(1.5, abs=0.15)  # WPNAV_SPEED_DN above LAND_ALT_LOW
    await copter.until(lambda: fw.model.position_ned[2] > -5.0, 15.0, "5 m")
    assert fw.model.kinematics().velocity[2] == pytest.approx(0.5, abs=0.05)  # LAND_SPEED
    await copter.until(lambda: fw.landed, 15.0, "touchdown")
    await copter.advance(10.5)  # DISARM_DELAY
    assert not fw.armed


async def test_formation_sitl_firmware_option_selects_the_personality() -> None:
    import argparse

    from autopilot import sitl_cli
    from sitl.ardupilot.firmware import ArduPilotFirmware
    from sitl.firmware import Firmware

    def server(*argv: str):
        parser = argparse.ArgumentParser()
        sitl_cli.add_arguments(parser)
        return sitl_cli.build_server(parser.parse_args(["missions/paper-spiral.toml", "--base-port", "20000", *argv]))

    ardupilot = server("--firmware", "ardupilot")
    assert all(isinstance(v.firmware, ArduPilotFirmware) for v in ardupilot.vehicles)
    assert [v.spec.firmware for v in ardupilot.vehicles] == ["ardupilot"] * 4
    assert all(type(v.firmware) is Firmware for v in server().vehicles)  # PX4 by default
    leader = ardupilot.vehicles[0].firmware
    assert leader.params["MOT_THST_HOVER"] == pytest.approx(leader.model.airframe.hover_thrust_normalized)
    assert leader.params["ANGLE_MAX"] == pytest.approx(math.degrees(0.87) * 100, abs=1)  # the mission's tilt_max
