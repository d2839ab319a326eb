"""PX4's setpoint saturations and the geofence (sitl.limits, sitl.geofence): absurd setpoints never fly (Lockstep)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import POSITION_YAW, VELOCITY_YAW, Harness, px4_mode_params

from autopilot.control.rotation import euler_to_quaternion
from sitl.geofence import HARD_CEILING_M
from sitl.modes import Mode

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(120)]

HUGE = 3.4e38  # ~ FLT_MAX: what a float32 field carries at worst (NaN/inf are dropped by decoding)
HOVER = 0.5
RATES_IGNORED = 7
ATTITUDE_IGNORED = 128
ACCEL_ONLY = 0b1100_0011_1111  # ax, ay, az (+ yaw ignored, yaw rate ignored)


def level(h: Harness, thrust: float = HOVER, rates=(0.0, 0.0, 0.0), mask: int = RATES_IGNORED):
    return lambda: h.client.attitude_target(euler_to_quaternion(0.0, 0.0, 0.0), thrust, mask, rates=rates)


async def offboard_at(h: Harness, altitude: float) -> None:
    await h.arm_and_take_off(altitude)
    send = level(h)
    await h.stream(send, 1.1)
    send()
    assert await h.command(mavlink.MAV_CMD_DO_SET_MODE, *px4_mode_params(6)) == mavlink.MAV_RESULT_ACCEPTED


def altitude(h: Harness) -> float:
    fw = h.vehicle.firmware
    return fw.home[2] - h.vehicle.model.position_ned[2]


async def watch(h: Harness, send, seconds: float) -> tuple[float, float]:
    """Stream ``send`` for ``seconds``; (lowest, highest) altitude above home meanwhile."""
    low, high = math.inf, -math.inf
    for _ in range(round(seconds / 0.1)):
        await h.stream(send, 0.1)
        low, high = min(low, altitude(h)), max(high, altitude(h))
    return low, high


async def test_thrust_outside_0_1_is_rejected_and_counted_and_the_offboard_loss_failsafe_holds(quad: Harness) -> None:
    await offboard_at(quad, 5.0)
    fw = quad.vehicle.firmware
    bad_before = fw.stats.bad_setpoints
    low, high = await watch(quad, level(quad, thrust=HUGE), 3.0)
    assert fw.intake.limits.stats.rejected["thrust_range"] >= 50
    assert fw.stats.bad_setpoints - bad_before == fw.intake.limits.stats.rejected["thrust_range"]
    assert fw.mode is Mode.AUTO_LOITER and fw.armed  # the rejected stream is no stream: COM_OBL_RC_ACT hold
    assert low > 4.0 and high < 6.0
    quad.client.attitude_target((1, 0, 0, 0), -0.1)
    quad.client.attitude_target((1, 0, 0, 0), 1.0 + 1e-6)
    await quad.server.step()
    assert fw.intake.limits.stats.rejected["thrust_range"] >= 52


async def test_an_absurd_velocity_is_clamped_to_the_mpc_velocity_limits(quad: Harness) -> None:
    await offboard_at(quad, 5.0)
    model = quad.vehicle.model

    def fly_away() -> None:
        quad.client.position_target(VELOCITY_YAW, vel=(HUGE, -HUGE, 0.0))

    low, high = await watch(quad, fly_away, 10.0)  # PX4 velocity PI (1.8, 0.4): ~10 % overshoot, slow to settle
    v = model.kinematics().velocity
    assert math.hypot(v[0], v[1]) == pytest.approx(5.0, abs=0.15)  # MPC_XY_VEL_MAX
    assert low > 4.5 and high < 5.5
    assert quad.vehicle.firmware.intake.limits.stats.clamped["velocity"] > 0

    def climb() -> None:
        quad.client.position_target(VELOCITY_YAW, vel=(0.0, 0.0, -HUGE))

    await quad.stream(climb, 8.0)
    assert -model.kinematics().velocity[2] == pytest.approx(3.0, abs=0.1)  # MPC_Z_VEL_MAX_UP


async def test_an_absurd_acceleration_is_clamped_to_what_tilt_and_thrust_allow(quad: Harness) -> None:
    await offboard_at(quad, 10.0)

    def shove() -> None:
        quad.client.position_target(ACCEL_ONLY, acc=(HUGE, 0.0, HUGE))

    low, _high = await watch(quad, shove, 1.0)
    fw = quad.vehicle.firmware
    assert fw.armed and fw.intake.limits.stats.clamped["acceleration"] > 0
    assert low > 3.0  # az = +g down is at most free fall for one second (4.9 m), never a crash
    k = quad.vehicle.model.kinematics()
    assert all(math.isfinite(c) for c in (*k.position, *k.velocity, *k.euler))
    assert math.degrees(abs(k.euler[1])) <= 45.5  # MPC_TILTMAX_AIR


async def test_body_rates_and_rate_feed_forward_are_clamped_to_mc_rate_max(quad: Harness) -> None:
    await offboard_at(quad, 5.0)
    fw = quad.vehicle.firmware
    spin = level(quad, rates=(0.0, 0.0, HUGE), mask=ATTITUDE_IGNORED)
    low, high = await watch(quad, spin, 2.0)
    assert quad.client.last("ATTITUDE").yawspeed == pytest.approx(math.radians(200.0), rel=0.05)  # MC_YAWRATE_MAX
    assert low > 4.0 and high < 6.0
    assert fw.setpoint.rates[2] == pytest.approx(math.radians(200.0))
    feed_forward = level(quad, rates=(HUGE, -HUGE, HUGE), mask=0)
    await quad.stream(feed_forward, 0.1)
    assert fw.setpoint.rate_ff == pytest.approx(tuple(math.radians(r) for r in (220.0, -220.0, 200.0)))
    assert fw.intake.limits.stats.clamped["rate"] > 0


async def test_position_targets_beyond_the_fence_or_the_sanity_bound_are_rejected(quad: Harness) -> None:
    quad.client.set_param("GF_MAX_HOR_DIST", 50.0)
    await offboard_at(quad, 5.0)
    fw = quad.vehicle.firmware
    stats = fw.intake.limits.stats
    quad.client.position_target(POSITION_YAW, pos=(HUGE, 0.0, -5.0))
    quad.client.position_target(POSITION_YAW, pos=(0.0, 0.0, -20_000.0))
    quad.client.position_target(POSITION_YAW, pos=(60.0, 0.0, -5.0))
    await quad.server.step()
    assert stats.rejected["position_sanity"] == 2 and stats.rejected["position_fence"] == 1
    quad.client.position_target(POSITION_YAW, pos=(40.0, 0.0, -5.0))
    await quad.server.step()
    assert fw.setpoint.position[0] == pytest.approx(40.0 + fw.local_origin[0])


async def test_climbing_at_full_thrust_stops_at_gf_max_ver_dist_with_gf_action_hold(quad: Harness) -> None:
    quad.client.set_param("GF_MAX_VER_DIST", 20.0)
    await offboard_at(quad, 5.0)
    fw = quad.vehicle.firmware
    low, high = await watch(quad, level(quad, thrust=1.0), 6.0)
    assert fw.mode is Mode.AUTO_LOITER and fw.armed and fw.supervisor.geofence.breaches == 1
    assert high < 20.0 and low > 4.0
    assert any(m.text == "Geofence breached" for m in quad.client.of_type("STATUSTEXT"))


async def test_without_a_fence_the_hard_ceiling_ends_offboard(quad: Harness) -> None:
    await offboard_at(quad, 5.0)
    fw = quad.vehicle.firmware
    _, high = await watch(quad, level(quad, thrust=1.0), 20.0)
    assert fw.mode is Mode.AUTO_LOITER and fw.armed and fw.supervisor.geofence.hard_stops >= 1
    assert 0.3 * HARD_CEILING_M < high < HARD_CEILING_M  # predicted: it stops below the ceiling
    assert fw.supervisor.geofence.breaches == 0
