"""Identity, telemetry streams, rates, timestamps and contents, over raw pymavlink (Lockstep)."""

from __future__ import annotations

from collections import Counter
from itertools import pairwise

import pymap3d
import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import Harness, HarnessFactory

from autopilot.control.rotation import euler_to_quaternion
from sitl.modes import Mode
from sitl.server import VehicleSpec

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(60)]

DEFAULT_HZ = {
    "HEARTBEAT": 1, "SYS_STATUS": 5, "SYSTEM_TIME": 1, "ATTITUDE": 100, "ATTITUDE_QUATERNION": 50,
    "LOCAL_POSITION_NED": 30, "ODOMETRY": 30, "GLOBAL_POSITION_INT": 50, "GPS_RAW_INT": 10, "EXTENDED_SYS_STATE": 5,
    "BATTERY_STATUS": 0.5, "HOME_POSITION": 0.5,
}


async def counts_over(harness: Harness, seconds: float) -> Counter[str]:
    """Messages of each type emitted in the next ``seconds`` of simulation time."""
    harness.client.clear()
    await harness.advance(seconds)
    return Counter(m.get_type() for m in harness.client.received)


async def test_heartbeat_identifies_a_px4_quadrotor_and_its_state(quad: Harness) -> None:
    await quad.advance(0.01)
    hb = quad.client.last("HEARTBEAT")
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4 and hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mavlink.MAV_STATE_STANDBY
    assert (hb.custom_mode >> 16 & 0xFF, hb.custom_mode >> 24) == (4, 3)  # AUTO.LOITER
    assert await quad.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    await quad.advance(1.0)
    hb = quad.client.last("HEARTBEAT")
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == mavlink.MAV_STATE_ACTIVE


async def test_rover_and_multiple_vehicles_have_their_own_system_ids(harness_factory: HarnessFactory) -> None:
    h = await harness_factory(["quad:a", "rover:b"])
    await h.advance(0.01)
    quad_hb, rover_hb = h.clients[0].last("HEARTBEAT"), h.clients[1].last("HEARTBEAT")
    assert quad_hb.get_srcSystem() == 1 and quad_hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert rover_hb.get_srcSystem() == 2 and rover_hb.type == mavlink.MAV_TYPE_GROUND_ROVER
    assert [v.sysid for v in h.server.vehicles] == [1, 2]


async def test_default_rates_are_px4_onboard_link_rates(quad: Harness) -> None:
    await quad.advance(2.0)
    counts = await counts_over(quad, 2.0)
    for name, hz in DEFAULT_HZ.items():
        assert counts[name] == pytest.approx(2.0 * hz, abs=1), name


async def test_set_message_interval_changes_the_rate_and_minus_one_stops_it(quad: Harness) -> None:
    lpn, att = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE
    assert await quad.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, lpn, 4000) == mavlink.MAV_RESULT_ACCEPTED
    assert await quad.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, att, -1) == mavlink.MAV_RESULT_ACCEPTED
    counts = await counts_over(quad, 1.0)
    assert counts["LOCAL_POSITION_NED"] == 250 and counts["ATTITUDE"] == 0
    assert await quad.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, att, 0) == mavlink.MAV_RESULT_ACCEPTED
    assert (await counts_over(quad, 1.0))["ATTITUDE"] == 100
    assert await quad.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, lpn, 1000) == mavlink.MAV_RESULT_ACCEPTED
    assert (await counts_over(quad, 1.0))["LOCAL_POSITION_NED"] == 500  # capped at the tick rate
    assert await quad.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000) == mavlink.MAV_RESULT_DENIED


async def test_request_message_sends_one_message_after_the_ack(quad: Harness) -> None:
    assert await quad.command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                              mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mavlink.MAV_RESULT_ACCEPTED
    types = [m.get_type() for m in quad.client.received]
    assert types.index("COMMAND_ACK") < types.index("AUTOPILOT_VERSION")
    version = quad.client.last("AUTOPILOT_VERSION")
    for capability in ("MAVLINK2", "COMMAND_INT", "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED",
                       "PARAM_FLOAT"):
        assert version.capabilities & getattr(mavlink, f"MAV_PROTOCOL_CAPABILITY_{capability}"), capability
    assert version.flight_sw_version >> 24 == 1
    assert await quad.command(mavlink.MAV_CMD_REQUEST_MESSAGE,
                              mavlink.MAVLINK_MSG_ID_HOME_POSITION) == mavlink.MAV_RESULT_ACCEPTED
    assert len(quad.client.of_type("HOME_POSITION")) == 1
    assert await quad.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 9999) == mavlink.MAV_RESULT_DENIED
    assert await quad.command(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert len(quad.client.of_type("AUTOPILOT_VERSION")) == 1


async def test_timestamps_come_from_the_simulation_clock(quad: Harness) -> None:
    await quad.advance(0.5)
    stamps = [m.time_boot_ms for m in quad.client.of_type("ATTITUDE")]
    assert stamps == sorted(stamps) and stamps[0] == 0 and stamps[-1] == 500
    assert all(b - a == 10 for a, b in pairwise(stamps))
    odom = quad.client.last("ODOMETRY")
    assert odom.time_usec % 1000 == 0 and odom.time_usec <= 500_000


async def test_timesync_answers_with_simulation_time_and_echoes_ts1(quad: Harness) -> None:
    await quad.advance(0.25)
    quad.client.send(mavlink.MAVLink_timesync_message(0, 123456789))
    now_ns = quad.server.clock.now_us * 1000
    await quad.server.step()
    reply = quad.client.last("TIMESYNC")
    assert (reply.tc1, reply.ts1) == (now_ns, 123456789)


async def test_ping_is_answered(quad: Harness) -> None:
    quad.client.send(mavlink.MAVLink_ping_message(42, 7, 0, 0))
    await quad.server.step()
    reply = quad.client.last("PING")
    assert (reply.time_usec, reply.seq, reply.target_system) == (42, 7, 255)


async def test_position_and_attitude_messages_report_the_true_state(quad: Harness) -> None:
    await quad.arm_and_take_off(2.5)
    await quad.advance(0.5)
    await quad.until(lambda: quad.server.clock.boot_ms % 100 == 0, 0.2)  # on the 100, 50 Hz grids
    fw = quad.vehicle.firmware
    k = fw.model.kinematics()
    t_ms = quad.server.clock.boot_ms
    lpn = quad.client.of_type("LOCAL_POSITION_NED")[-1]
    att = [m for m in quad.client.of_type("ATTITUDE") if m.time_boot_ms == t_ms][-1]
    attq = [m for m in quad.client.of_type("ATTITUDE_QUATERNION") if m.time_boot_ms == t_ms][-1]
    assert lpn.z == pytest.approx(k.position[2], abs=0.02) and lpn.z == pytest.approx(-2.5, abs=0.1)
    assert (att.roll, att.pitch, att.yaw) == pytest.approx(k.euler, abs=1e-6)
    q = euler_to_quaternion(*k.euler)
    assert (attq.q1, attq.q2, attq.q3, attq.q4) == pytest.approx(q, abs=1e-6)
    gpi = quad.client.last("GLOBAL_POSITION_INT")
    lat, lon, alt = pymap3d.ned2geodetic(*k.position, 47.397742, 8.545594, 488.0)
    assert gpi.lat == pytest.approx(lat * 1e7, abs=2) and gpi.lon == pytest.approx(lon * 1e7, abs=2)
    assert gpi.alt == pytest.approx(alt * 1000, abs=20) and gpi.relative_alt == pytest.approx(2500, abs=100)
    gps = quad.client.last("GPS_RAW_INT")
    assert gps.fix_type == mavlink.GPS_FIX_TYPE_3D_FIX and gps.satellites_visible == 10
    odom = quad.client.last("ODOMETRY")
    assert (odom.frame_id, odom.child_frame_id) == (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD)
    assert odom.z == pytest.approx(-2.5, abs=0.1)
    assert quad.client.last("EXTENDED_SYS_STATE").landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
    assert fw.mode is Mode.AUTO_LOITER


async def test_sys_status_and_battery_report_a_discharging_battery(quad: Harness) -> None:
    await quad.advance(2.1)
    status = quad.client.last("SYS_STATUS")
    assert status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_GPS
    assert status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert status.voltage_battery == pytest.approx(12600, abs=100) and status.battery_remaining == 100
    idle = quad.client.last("BATTERY_STATUS")
    assert idle.current_battery == pytest.approx(40, abs=5)  # 0.4 A of avionics, cA
    assert sum(v for v in idle.voltages if v != 65535) == pytest.approx(12600, abs=100)
    await quad.arm_and_take_off(2.5)
    await quad.advance(2.0)
    flying = quad.client.last("BATTERY_STATUS")
    assert flying.current_battery > 800  # hover draws ~10 A
    assert flying.current_consumed > idle.current_consumed
    assert quad.client.last("SYS_STATUS").voltage_battery < status.voltage_battery


async def test_each_vehicle_has_its_own_local_frame_and_geodetic_position(harness_factory: HarnessFactory) -> None:
    h = await harness_factory([VehicleSpec("a", "quad"), VehicleSpec("b", "quad", (10.0, -5.0, 0.0), 0.5)])
    await h.advance(0.5)
    a_lpn, b_lpn = h.clients[0].last("LOCAL_POSITION_NED"), h.clients[1].last("LOCAL_POSITION_NED")
    assert (b_lpn.x, b_lpn.y, b_lpn.z) == pytest.approx((0.0, 0.0, 0.0)) == (a_lpn.x, a_lpn.y, a_lpn.z)
    a_gpi, b_gpi = h.clients[0].last("GLOBAL_POSITION_INT"), h.clients[1].last("GLOBAL_POSITION_INT")
    north, east, _ = pymap3d.geodetic2ned(b_gpi.lat * 1e-7, b_gpi.lon * 1e-7, 488.0, a_gpi.lat * 1e-7,
                                          a_gpi.lon * 1e-7, 488.0)
    assert (north, east) == pytest.approx((10.0, -5.0), abs=0.05)
    assert h.clients[1].last("ATTITUDE").yaw == pytest.approx(0.5)
    home = h.clients[1].last("HOME_POSITION")
    assert (home.x, home.y, home.z) == (0.0, 0.0, 0.0) and (home.latitude, home.longitude) == (b_gpi.lat, b_gpi.lon)
    assert await h.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
                           client=1) == mavlink.MAV_RESULT_ACCEPTED
    origin = h.clients[1].last("GPS_GLOBAL_ORIGIN")
    assert (origin.latitude, origin.longitude) == (b_gpi.lat, b_gpi.lon)
