"""Helpers shared by the link tests (a uniquely named module: ``conftest`` imports are ambiguous across test dirs)."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Any

from link_fake_autopilot import FakeAutopilot

from link import Vehicle

SpawnFake = Callable[..., Awaitable[FakeAutopilot]]


def leaked_tasks() -> list[asyncio.Task[Any]]:
    """Tasks still alive besides the current one."""
    return [task for task in asyncio.all_tasks() if task is not asyncio.current_task()]


async def start_endless_wait(vehicle: Vehicle) -> asyncio.Task[None]:
    """A task blocked in ``vehicle.wait_for`` on a never-true predicate, returned once the wait is registered."""
    registered = asyncio.Event()

    def never(_: Vehicle) -> bool:
        registered.set()
        return False

    task = asyncio.create_task(vehicle.wait_for(never, timeout=None, description="forever"))
    await registered.wait()
    return task
