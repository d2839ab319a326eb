"""The live view of a lockstep flight: phase, mission time, units and the measured error in mm."""

from __future__ import annotations

import asyncio

import pytest
from companion_helpers import hover_mission, lockstep_flight, with_duration
from rich.console import Console

from autopilot.companion.live import LiveView

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(120)]


async def test_the_live_view_of_a_lockstep_flight_in_its_mission(tmp_path) -> None:
    async with lockstep_flight(with_duration(hover_mission(), 6.0), tmp_path) as (companion, _):
        flight = asyncio.create_task(companion.fly())
        await companion.wait_until(lambda: (companion.mission_time or 0.0) >= 2.0, 60.0, "mission t = 2 s")
        console = Console(record=True, width=200)
        console.print(LiveView(companion, console).render())
        errors_mm = {c.name: companion.position_error(c) * 1e3 for c in companion.crafts}
        flight.cancel()
        with pytest.raises(asyncio.CancelledError):
            await asyncio.wait_for(flight, 60.0)
    text = console.export_text()
    for unit_label in ("|e_xy| measured [mm]", "alt [m]", "age [ms]", "rtt [ms]", "loss [%]"):
        assert unit_label in text, text
    assert "phase mission" in text and "% of the flight" in text and "/ 6 s" in text
    for name, error in errors_mm.items():
        row = next(line for line in text.splitlines() if line.startswith(name))
        assert f"{error:.1f}" in row, (row, error)
