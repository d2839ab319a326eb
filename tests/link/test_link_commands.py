"""The MAVLink command protocol against the fake autopilot's scripted ACK behaviour."""

from __future__ import annotations

import math

import pytest
from link_fake_autopilot import AckScript, FakeAutopilot
from link_test_helpers import SpawnFake
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link import CommandFailed, CommandPolicy, CommandTimeout, Connection, MavResult, Vehicle

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(20)]

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
FAST = CommandPolicy(timeout_s=0.1, retries=3, in_progress_timeout_s=2.0)


@pytest.fixture
def fast_vehicle(vehicle: Vehicle) -> Vehicle:
    vehicle.command_policy = FAST
    return vehicle


async def test_dropped_acks_are_retransmitted_with_incremented_confirmation(
    fast_vehicle: Vehicle, fake: FakeAutopilot
) -> None:
    fake.ack_scripts[ARM] = AckScript(drop_first=2)
    assert await fast_vehicle.arm() is MavResult.ACCEPTED
    assert [m.confirmation for m in fake.received_of("COMMAND_LONG")] == [0, 1, 2]
    await fast_vehicle.wait_armed(True, timeout=5)


async def test_in_progress_extends_the_wait_without_retransmitting(fast_vehicle: Vehicle, fake: FakeAutopilot) -> None:
    fake.ack_scripts[mavlink.MAV_CMD_NAV_TAKEOFF] = AckScript(
        results=(MavResult.IN_PROGRESS, MavResult.ACCEPTED),
        progress=42,
        final_delay_s=0.4,  # 4x the ACK timeout
    )
    progress: list[int | None] = []
    result = await fast_vehicle.command_long(
        mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10, on_progress=progress.append
    )
    assert result is MavResult.ACCEPTED
    assert progress == [42]
    assert len(fake.received_of("COMMAND_LONG")) == 1


async def test_in_progress_without_a_final_ack_times_out(fast_vehicle: Vehicle, fake: FakeAutopilot) -> None:
    fake.ack_scripts[ARM] = AckScript(results=(MavResult.IN_PROGRESS, MavResult.ACCEPTED), final_delay_s=60)
    fast_vehicle.command_policy = CommandPolicy(timeout_s=0.1, retries=3, in_progress_timeout_s=0.2)
    with pytest.raises(CommandTimeout, match="1 attempt\\)"):
        await fast_vehicle.arm()


async def test_timeout_raises_command_timeout_naming_the_command(fast_vehicle: Vehicle, fake: FakeAutopilot) -> None:
    fake.ack_scripts[ARM] = AckScript(drop_first=100)
    with pytest.raises(CommandTimeout) as raised:
        await fast_vehicle.command_long(ARM, 1, retries=2)
    message = str(raised.value)
    assert "vehicle 1/1" in message and "MAV_CMD_COMPONENT_ARM_DISARM (400)" in message and "3 attempts" in message
    assert raised.value.command == ARM and raised.value.attempts == 3
    assert isinstance(raised.value, TimeoutError)
    assert [m.confirmation for m in fake.received_of("COMMAND_LONG")] == [0, 1, 2]


@pytest.mark.parametrize("result", [MavResult.DENIED, MavResult.UNSUPPORTED, MavResult.TEMPORARILY_REJECTED])
async def test_refusals_are_returned_or_raised_on_check(
    fast_vehicle: Vehicle, fake: FakeAutopilot, result: MavResult
) -> None:
    fake.ack_scripts[ARM] = AckScript(results=(result,))
    assert await fast_vehicle.command_long(ARM, 1) is result
    with pytest.raises(
        CommandFailed, match=f"MAV_CMD_COMPONENT_ARM_DISARM \\(400\\) failed with MAV_RESULT {result.name}"
    ) as raised:
        await fast_vehicle.arm()
    assert raised.value.result is result


async def test_acks_for_other_commands_or_other_gcs_are_ignored(fast_vehicle: Vehicle, fake: FakeAutopilot) -> None:
    fake.ack_scripts[ARM] = AckScript(drop_first=1)
    fake.send(mavlink.MAVLink_command_ack_message(ARM, MavResult.DENIED, 0, 0, 42, 190))  # to another GCS
    fake.send(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_NAV_LAND, MavResult.DENIED, 0, 0, 200, 191))
    assert await fast_vehicle.arm() is MavResult.ACCEPTED


async def test_command_int(fast_vehicle: Vehicle, fake: FakeAutopilot) -> None:
    fake.ack_scripts[mavlink.MAV_CMD_DO_REPOSITION] = AckScript(drop_first=1)
    result = await fast_vehicle.command_int(
        mavlink.MAV_CMD_DO_REPOSITION,
        -1,
        0,
        0,
        math.nan,
        473977420,
        85455940,
        500.0,
        frame=mavlink.MAV_FRAME_GLOBAL_INT,
    )
    assert result is MavResult.ACCEPTED
    sent = fake.received_of("COMMAND_INT")
    assert len(sent) == 2 and sent[0].x == 473977420 and sent[0].frame == mavlink.MAV_FRAME_GLOBAL_INT


async def test_helpers_send_the_expected_commands(fast_vehicle: Vehicle, fake: FakeAutopilot) -> None:
    await fast_vehicle.disarm(force=True)
    await fast_vehicle.set_message_interval("ATTITUDE", 50)
    await fast_vehicle.set_message_interval(mavlink.MAVLINK_MSG_ID_ODOMETRY, 0)
    await fast_vehicle.request_message("HOME_POSITION")
    await fast_vehicle.return_to_launch()
    disarm, interval, stop, request, rtl = fake.received_of("COMMAND_LONG")
    assert (disarm.command, disarm.param1, disarm.param2) == (ARM, 0, 21196)
    assert (interval.command, interval.param1, interval.param2) == (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 20_000)
    assert (stop.param1, stop.param2) == (mavlink.MAVLINK_MSG_ID_ODOMETRY, -1)
    assert (request.command, request.param1) == (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
    assert rtl.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert all(m.target_system == 1 and m.target_component == 1 for m in fake.received)


async def test_px4_set_mode_takeoff_and_land(fast_vehicle: Vehicle, fake: FakeAutopilot) -> None:
    await fast_vehicle.set_mode("AUTO.LOITER")
    await fast_vehicle.wait_mode("AUTO.LOITER", timeout=5)
    fake.send(mavlink.MAVLink_home_position_message(0, 0, 488_000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
    await fast_vehicle.wait_for(lambda v: v.home is not None, 5, "HOME_POSITION")
    await fast_vehicle.takeoff(5.0)
    await fast_vehicle.land()
    await fast_vehicle.wait_mode("AUTO.LAND", timeout=5)
    set_mode, takeoff, land = fake.received_of("COMMAND_LONG")
    assert (set_mode.command, set_mode.param1, set_mode.param2, set_mode.param3) == (
        mavlink.MAV_CMD_DO_SET_MODE,
        1,
        4,
        3,
    )
    assert (land.command, land.param2, land.param3) == (mavlink.MAV_CMD_DO_SET_MODE, 4, 6)
    assert takeoff.command == mavlink.MAV_CMD_NAV_TAKEOFF and takeoff.param7 == pytest.approx(493.0)
    assert math.isnan(takeoff.param5) and math.isnan(takeoff.param6)
    assert fast_vehicle.offboard_mode(attitude_control=True) == "OFFBOARD"


@pytest.mark.parametrize(
    ("vehicle_type", "attitude_control", "offboard", "number"),
    [(mavlink.MAV_TYPE_QUADROTOR, True, "GUIDED_NOGPS", 20), (mavlink.MAV_TYPE_GROUND_ROVER, False, "GUIDED", 15)],
)
async def test_ardupilot_modes_and_takeoff(
    connection: Connection, spawn_fake: SpawnFake, vehicle_type: int, attitude_control: bool, offboard: str, number: int
) -> None:
    fake = await spawn_fake(system_id=2, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, vehicle_type=vehicle_type)
    vehicle = Vehicle(connection, 2, 1, command_policy=FAST)
    await vehicle.wait_heartbeat(5)
    mode = vehicle.offboard_mode(attitude_control)
    assert mode == offboard
    await vehicle.set_mode(mode)
    await vehicle.wait_mode(offboard, timeout=5)
    assert fake.custom_mode == number
    await vehicle.takeoff(3.0)
    takeoff = fake.received_of("COMMAND_LONG")[-1]
    assert takeoff.param7 == 3.0 and takeoff.param5 == 0
    await vehicle.hold()
    await vehicle.wait_mode(vehicle.hold_mode(), timeout=5)
