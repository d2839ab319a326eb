"""What the abort tells the user: per vehicle, the command sent and what came back (``abort_commands``,
``events``), also when a vehicle refuses its LAND and is held instead."""

from __future__ import annotations

import asyncio

import pytest
from companion_helpers import hover_mission, lockstep_flight
from pymavlink.dialects.v20 import common as mavlink

from autopilot.companion.runner import Companion
from sitl.firmware import Firmware
from sitl.modes import Mode

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(90)]


def _refuse_land(firmware: Firmware) -> None:
    commands = firmware._commands  # the SITL's command table (MAV_CMD -> handler)
    accept = commands[mavlink.MAV_CMD_DO_SET_MODE]

    def set_mode(cmd) -> int:
        if Mode.from_main_sub(cmd.whole(1), cmd.whole(2)) is Mode.AUTO_LAND:
            return mavlink.MAV_RESULT_DENIED
        return accept(cmd)

    commands[mavlink.MAV_CMD_DO_SET_MODE] = set_mode


async def _cancel_in_the_mission(companion: Companion) -> None:
    flight = asyncio.create_task(companion.fly())
    await companion.wait_until(lambda: (companion.mission_time or 0.0) > 1.0, 60.0, "the mission")
    flight.cancel()
    with pytest.raises(asyncio.CancelledError):
        await asyncio.wait_for(flight, 60.0)


async def test_the_abort_records_what_each_vehicle_was_commanded_and_answered(tmp_path) -> None:
    async with lockstep_flight(hover_mission(), tmp_path) as (companion, sitl):
        _refuse_land(sitl.server.vehicle("f2").firmware)
        await _cancel_in_the_mission(companion)
        assert companion.abort_commands == ("leader: AUTO.LAND sent, accepted", "f1: AUTO.LAND sent, accepted",
                                            "f2: AUTO.LAND sent, refused → AUTO.LOITER, accepted")
        events = companion.result().events
        assert [e for e in events if e.startswith("abort: ")] == [f"abort: {c}" for c in companion.abort_commands]
