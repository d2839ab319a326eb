"""The live view of `formation fly`: one row per vehicle and a progress bar over mission time (rich).

It renders right after a loop tick (the most slack before the next deadline) about
``REFRESH_HZ`` times per wall second, never from inside the tick.
"""

from __future__ import annotations

import asyncio
import math

from rich.console import Console, Group
from rich.live import Live
from rich.progress import BarColumn, Progress, TextColumn
from rich.table import Table

from .runner import Companion, Craft

REFRESH_HZ = 5.0


def _ms(seconds: float | None) -> str:
    return "—" if seconds is None or not math.isfinite(seconds) else f"{seconds * 1e3:.0f}"


class LiveView:
    """Shows ``companion``'s state on ``console`` while ``run`` is awaited (cancel to stop)."""

    def __init__(self, companion: Companion, console: Console) -> None:
        self._companion = companion
        self._console = console
        self._progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                  TextColumn("{task.completed:.1f} / {task.total:.0f} s"), console=console)
        self._task = self._progress.add_task("mission", total=companion.mission.duration_s)

    async def run(self) -> None:
        with Live(self._render(), console=self._console, auto_refresh=False, transient=False) as live:
            period = 1.0 / REFRESH_HZ
            while True:
                await asyncio.sleep(period)
                await self._companion.next_tick()
                live.update(self._render(), refresh=True)

    def _render(self) -> Group:
        c = self._companion
        self._progress.update(self._task, completed=c.mission_time or 0.0,
                              description=f"{c.mission.name}: {c.phase.value}")
        table = Table(box=None, pad_edge=False)
        for column in ("vehicle", "status", "mode", "armed", "|e_xy| [cm]", "age [ms]", "rtt [ms]", "loss"):
            table.add_column(column, justify="left" if column in ("vehicle", "status", "mode") else "right")
        for craft in c.crafts:
            table.add_row(*self._row(craft))
        return Group(table, self._progress)

    def _row(self, craft: Craft) -> tuple[str, ...]:
        vehicle = craft.vehicle
        if vehicle is None:
            return craft.name, craft.status.value, "—", "—", "—", "—", "—", "—"
        stats = vehicle.stats
        error = self._companion.position_error(craft)
        return (craft.name, craft.status.value, vehicle.mode or "—", "yes" if vehicle.armed else "no",
                f"{error * 100:.1f}", _ms(craft.measurement_age_s), _ms(vehicle.round_trip_s),
                f"{stats.loss_ratio:.1%}")

