"""Refused mode switches: the companion never carries on as if a vehicle had switched.

The bundled SITL is made to refuse one DO_SET_MODE (MAV_RESULT_DENIED) by wrapping its command
handler; everything else about the flight is the lockstep hover trio.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import pytest
from companion_helpers import hover_mission, lockstep_flight
from pymavlink.dialects.v20 import common as mavlink

from autopilot.companion.errors import FlightError
from autopilot.companion.runner import Companion, Status
from sitl.firmware import Firmware
from sitl.modes import Mode

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(90)]

FLIGHT_TIMEOUT_S = 60.0  # wall


def refuse_mode(firmware: Firmware, refused: Mode) -> Callable[[], int]:
    """Make ``firmware`` answer MAV_RESULT_DENIED to every DO_SET_MODE to ``refused``; returns the refusal count."""
    commands = firmware._commands  # the SITL's command table (MAV_CMD -> handler)
    accept = commands[mavlink.MAV_CMD_DO_SET_MODE]
    refusals = 0

    def set_mode(cmd) -> int:
        nonlocal refusals
        if Mode.from_main_sub(cmd.whole(1), cmd.whole(2)) is refused:
            refusals += 1
            return mavlink.MAV_RESULT_DENIED
        return accept(cmd)

    commands[mavlink.MAV_CMD_DO_SET_MODE] = set_mode
    return lambda: refusals


async def test_a_refused_offboard_switch_aborts_the_flight_and_lands_everyone(tmp_path) -> None:
    async with lockstep_flight(hover_mission(), tmp_path) as (companion, sitl):
        f1 = sitl.server.vehicle("f1").firmware
        refusals = refuse_mode(f1, Mode.OFFBOARD)
        with pytest.raises(FlightError, match=r"f1: OFFBOARD refused"):
            await asyncio.wait_for(companion.fly(), FLIGHT_TIMEOUT_S)
        assert refusals() >= 1 and companion.mission_time is None  # never flown in formation
        firmwares = [v.firmware for v in sitl.server.vehicles]
        assert all(fw.mode is Mode.AUTO_LAND for fw in firmwares)  # f1 included: only OFFBOARD is refused
        assert all(c.stream is None and c.status is Status.LANDING for c in companion.crafts)
        for _ in range(100):  # they never left the ground: landed, they disarm on their own
            await sitl.server.advance(0.1)
            if not any(fw.armed for fw in firmwares):
                break
        assert all(fw.landed and not fw.armed for fw in firmwares)


async def _cancel_in_the_mission(companion: Companion) -> None:
    flight = asyncio.create_task(companion.fly())
    await companion.wait_until(lambda: (companion.mission_time or 0.0) > 1.0, 60.0, "the mission")
    flight.cancel()
    with pytest.raises(asyncio.CancelledError):
        await asyncio.wait_for(flight, FLIGHT_TIMEOUT_S)


async def test_a_refused_land_on_abort_holds_that_vehicle_instead(tmp_path) -> None:
    async with lockstep_flight(hover_mission(), tmp_path) as (companion, sitl):
        f2 = sitl.server.vehicle("f2").firmware
        refusals = refuse_mode(f2, Mode.AUTO_LAND)
        await _cancel_in_the_mission(companion)
        assert refusals() >= 1
        assert f2.mode is Mode.AUTO_LOITER  # its hold, commanded before its setpoints stopped
        assert all(sitl.server.vehicle(n).firmware.mode is Mode.AUTO_LAND for n in ("leader", "f1"))
        assert all(c.stream is None and c.status is Status.LANDING for c in companion.crafts)
