"""AUTO.MISSION in the SITL (Lockstep, raw pymavlink): items flown in order, geofence plan, rally RTL."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import Harness, px4_mode_params
from test_sitl_mission_protocol import FENCE, LAT0, LON0, MISSION, RALLY, item, upload

from sitl.modes import Mode
from sitl.navigator import Phase

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(120)]

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DEG_E7_PER_M = 1e7 / 111_320.0  # latitude, approximately


def north(m: float) -> int:
    return LAT0 + round(m * DEG_E7_PER_M)


async def test_a_mission_flies_takeoff_speed_waypoints_loiter_and_land(quad: Harness) -> None:
    fw = quad.vehicle.firmware
    nan = math.nan
    items = [
        item(0, mavlink.MAV_CMD_NAV_TAKEOFF, z=4.0, params=(0.0, 0.0, 0.0, nan)),
        item(
            1,
            mavlink.MAV_CMD_DO_CHANGE_SPEED,
            frame=mavlink.MAV_FRAME_MISSION,
            x=0,
            y=0,
            z=0.0,
            params=(1.0, 3.0, -1.0, 0.0),
        ),
        item(2, x=north(8.0), z=4.0, params=(1.0, 0.5, 0.0, nan)),  # hold 1 s, acceptance 0.5 m
        item(3, mavlink.MAV_CMD_NAV_LOITER_TIME, x=north(8.0), y=LON0 + 100, z=5.0, params=(2.0, 0.0, 0.0, 0.0)),
        item(4, mavlink.MAV_CMD_NAV_LAND, x=north(0.0), y=LON0, z=0.0, params=(0.0, 0.0, 0.0, nan)),
    ]
    assert (await upload(quad, items)).type == mavlink.MAV_MISSION_ACCEPTED
    # with no mission the mode is refused; with one it is entered and the mission starts on arming
    assert await quad.command(ARM, 1) == ACCEPTED
    assert await quad.command(mavlink.MAV_CMD_MISSION_START, 0, 0) == ACCEPTED and fw.mode is Mode.AUTO_MISSION
    reached: list[int] = []
    peak = {"speed": 0.0, "alt": 0.0}

    def track() -> None:
        for m in quad.client.of_type("MISSION_ITEM_REACHED"):
            if m.seq not in reached:
                reached.append(m.seq)
        quad.client.received.clear()
        k = fw.model.kinematics()
        peak["speed"] = max(peak["speed"], math.hypot(k.velocity[0], k.velocity[1]))
        peak["alt"] = max(peak["alt"], fw.home[2] - k.position[2])

    await quad.until(lambda: reached == [0] or bool(track()), 20.0, "takeoff reached")
    assert abs(peak["alt"] - 4.0) < 0.5
    start_wp = quad.server.now_s
    await quad.until(lambda: 2 in reached or bool(track()), 30.0, "waypoint reached")
    assert quad.server.now_s - start_wp > 1.0 + 8.0 / 3.0 - 0.5  # flew ~8 m at <= 3 m/s, held 1 s
    assert peak["speed"] < 3.0 * 1.2  # DO_CHANGE_SPEED 3 m/s (MPC_XY_CRUISE is 5)
    assert reached == [0, 1, 2]
    n, e, _ = fw.model.position_ned
    assert math.hypot(n - 8.0, e) < 0.5 + 0.3
    await quad.until(lambda: 3 in reached or bool(track()), 30.0, "loiter reached")
    await quad.until(lambda: 4 in reached or bool(track()), 40.0, "landed")
    assert reached == [0, 1, 2, 3, 4] and fw.landed
    assert math.hypot(*fw.model.position_ned[:2]) < 0.5
    await quad.advance(1.2)
    assert quad.client.last("MISSION_CURRENT").mission_state == mavlink.MISSION_STATE_COMPLETE
    await quad.until(lambda: not fw.armed, 5.0, "auto-disarm after landing")


async def test_mission_mode_needs_a_mission_and_set_mode_enters_it(quad: Harness) -> None:
    fw = quad.vehicle.firmware
    mission_mode = px4_mode_params(4, 4)  # AUTO.MISSION
    assert await quad.command(mavlink.MAV_CMD_DO_SET_MODE, *mission_mode) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert "no mission" in quad.client.last("STATUSTEXT").text
    assert (await upload(quad, [item(0, x=north(3.0))])).type == mavlink.MAV_MISSION_ACCEPTED
    assert await quad.command(mavlink.MAV_CMD_DO_SET_MODE, *mission_mode) == ACCEPTED and fw.mode is Mode.AUTO_MISSION
    assert await quad.command(ARM, 1) == ACCEPTED  # a waypoint first: PX4 takes off to its altitude first
    await quad.until(lambda: fw.mission_runner.finished, 30.0, "mission finished")
    n, _, d = fw.model.position_ned
    assert abs(n - 3.0) < 2.0 and abs((fw.home[2] - d) - 5.0) < 0.8


async def test_a_fence_polygon_breach_takes_gf_action_and_rtl_goes_to_the_rally_point(quad: Harness) -> None:
    fw = quad.vehicle.firmware
    cmd = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    square = [(-10.0, -10.0), (-10.0, 10.0), (10.0, 10.0), (10.0, -10.0)]
    e7 = round(10.0 * DEG_E7_PER_M / math.cos(math.radians(47.4)))
    fence = [
        item(i, cmd, x=north(a), y=LON0 + round(b / 10.0 * e7), z=0.0, params=(4.0, 0, 0, 0), mission_type=FENCE)
        for i, (a, b) in enumerate(square)
    ]
    assert (await upload(quad, fence, FENCE)).type == mavlink.MAV_MISSION_ACCEPTED
    rally = [
        item(0, mavlink.MAV_CMD_NAV_RALLY_POINT, x=north(6.0), y=LON0, z=5.0, params=(0, 0, 0, 0), mission_type=RALLY)
    ]
    assert (await upload(quad, rally, RALLY)).type == mavlink.MAV_MISSION_ACCEPTED
    quad.client.set_param("GF_ACTION", 3)  # RTL
    quad.client.set_param("RTL_RETURN_ALT", 5.0)
    await quad.advance(0.1)
    slow = item(
        0,
        mavlink.MAV_CMD_DO_CHANGE_SPEED,
        frame=mavlink.MAV_FRAME_MISSION,
        x=0,
        y=0,
        z=0.0,
        params=(1.0, 2.0, -1.0, 0.0),
    )
    mission = [slow, item(1, x=north(25.0), z=4.0)]
    assert (await upload(quad, mission, MISSION)).type == mavlink.MAV_MISSION_ACCEPTED
    await quad.arm_and_take_off(4.0)
    assert await quad.command(mavlink.MAV_CMD_MISSION_START, 0, 0) == ACCEPTED
    await quad.until(lambda: fw.mode is Mode.AUTO_RTL, 20.0, "geofence breach")
    assert fw.supervisor.geofence.breaches == 1 and fw.model.position_ned[0] < 10.0 + 1.0
    assert any(s.text == "Geofence breached" for s in quad.client.of_type("STATUSTEXT"))
    await quad.until(lambda: fw.navigator.phase is Phase.RTL_RETURN, 10.0, "RTL return leg")
    n, e, _ = fw.navigator.target
    assert math.hypot(n - 6.0, e) < 0.1  # RTL returns to the rally point (nearer than home)
    await quad.until(lambda: fw.landed, 40.0, "RTL landed")
    n, e, _ = fw.model.position_ned
    assert math.hypot(n - 6.0, e) <= 0.1  # on the rally point (measured 7 mm), though the leg out was cut short
    assert len(fw.mission.plans[MISSION]) == 2  # the mission is kept
