"""The live view of `formation fly`: one row per vehicle and a progress bar over the whole flight (rich).

It renders right after a loop tick (the most slack before the next deadline) about
``REFRESH_HZ`` times per wall second, never from inside the tick. The error column is the quantity
the report uses (horizontal error against the current reference) in mm, from the measured state;
the progress bar weights the phases (connect, arm, approach, mission, stop, land).
"""

from __future__ import annotations

import asyncio

from rich.console import Console, Group
from rich.live import Live
from rich.progress import BarColumn, Progress, TextColumn
from rich.table import Table

from autopilot.control.loop import M_POS
from autopilot.inprocess import COMPILING_MESSAGE, needs_compile
from autopilot.units import DASH, fixed, label, mm, ms, percent

from .flight_phase import FlightPhase
from .runner import Companion, Craft

REFRESH_HZ = 5.0

# Share of the progress bar per stage, in flight order; the mission's share fills with mission time.
_STAGES: tuple[tuple[frozenset[FlightPhase], float], ...] = (
    (frozenset({FlightPhase.CONNECT, FlightPhase.HEALTHY, FlightPhase.STREAM}), 0.05),
    (frozenset({FlightPhase.ARM, FlightPhase.OFFBOARD}), 0.05),
    (frozenset({FlightPhase.APPROACH}), 0.10),
    (frozenset({FlightPhase.MISSION}), 0.65),
    (frozenset({FlightPhase.STOP}), 0.05),
    (frozenset({FlightPhase.LAND}), 0.10),
)
COLUMNS = ("vehicle", "status", "mode", "armed", label("|e_xy| measured", "mm"), label("alt", "m"),
           label("age", "ms"), label("rtt", "ms"), label("loss", "%"))


def flight_progress(phase: FlightPhase, mission_time: float | None, duration_s: float) -> float:
    """Fraction 0..1 of the whole flight (phases weighted as ``_STAGES``)."""
    if phase is FlightPhase.DONE:
        return 1.0
    done = 0.0
    for phases, weight in _STAGES:
        if phase in phases:
            if FlightPhase.MISSION in phases and mission_time is not None and duration_s > 0:
                done += weight * min(1.0, mission_time / duration_s)
            return done
        done += weight
    return done  # abort: where it stopped is not known here; the bar shows the stages passed


class LiveView:
    """Shows ``companion``'s state on ``console`` while ``run`` is awaited (cancel to stop)."""

    def __init__(self, companion: Companion, console: Console) -> None:
        self._companion = companion
        self._console = console
        self._duration = companion.mission.duration_s
        self._progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                  TextColumn("{task.percentage:>3.0f} % of the flight, mission "
                                             "{task.fields[t]} / {task.fields[dur]} s"), console=console)
        self._task = self._progress.add_task("flight", total=1.0, t=DASH, dur=f"{self._duration:.0f}")
        if needs_compile():  # the companion compiles its loop before the first tick: say so, not a blank screen
            console.print(COMPILING_MESSAGE)

    async def run(self) -> None:
        with Live(self.render(), console=self._console, auto_refresh=False, transient=False) as live:
            period = 1.0 / REFRESH_HZ
            while True:
                await asyncio.sleep(period)
                await self._companion.next_tick()
                live.update(self.render(), refresh=True)

    def render(self) -> Group:
        c = self._companion
        t = c.mission_time
        self._progress.update(self._task, completed=flight_progress(c.phase, t, self._duration),
                              description=f"{c.mission.name}: phase {c.phase.value}",
                              t=fixed(t, 1))
        table = Table(box=None, pad_edge=False)
        for column in COLUMNS:
            table.add_column(column, justify="left" if column in ("vehicle", "status", "mode") else "right")
        for craft in c.crafts:
            table.add_row(*self._row(craft))
        return Group(table, self._progress)

    def _row(self, craft: Craft) -> tuple[str, ...]:
        vehicle = craft.vehicle
        if vehicle is None:
            return (craft.name, craft.status.value, *([DASH] * (len(COLUMNS) - 2)))
        stats = vehicle.stats
        error = self._companion.position_error(craft)
        altitude = -float(self._companion.meas[craft.index, M_POS + 2])
        return (craft.name, craft.status.value, vehicle.mode or DASH, "yes" if vehicle.armed else "no",
                mm(error), fixed(altitude, 1), ms(craft.measurement_age_s), ms(vehicle.round_trip_s),
                percent(stats.loss_ratio).rstrip("%"))
