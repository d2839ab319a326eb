"""`formation fly MISSION --preflight`: the checklist on the console (preflight.py), exit 0 if every item passes."""

from __future__ import annotations

import asyncio
import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console

from autopilot.mission import Mission

from .errors import FlightError
from .options import FlyOptions
from .preflight import Item, render, run_preflight
from .targets import Endpoint

if TYPE_CHECKING:
    from .cli import BundledSettings

PREFLIGHT_CONNECT_TIMEOUT_S = 10.0


async def preflight(mission: Mission, options: FlyOptions, endpoints: dict[str, Endpoint],
                    bundled: BundledSettings | None, out: Path, key: bytes | None) -> list[Item]:
    from .cli import _vehicles  # the flight's own vehicles: URLs or the bundled SITL

    options = dataclasses.replace(options, connect_timeout_s=min(options.connect_timeout_s,
                                                                 PREFLIGHT_CONNECT_TIMEOUT_S))
    async with _vehicles(mission, options, endpoints, bundled, out, key) as companion:
        return await run_preflight(companion)


def run_preflight_cli(mission: Mission, options: FlyOptions, endpoints: dict[str, Endpoint],
                      bundled: BundledSettings | None, out: Path, key: bytes | None, console: Console) -> int:
    """Print the checklist; 0 when every item passes, else 1."""
    try:
        items = asyncio.run(preflight(mission, options, endpoints, bundled, out, key))
    except FlightError as exc:
        console.print(f"✘ preflight: {exc}", markup=False, highlight=False, soft_wrap=True)
        return 1
    for line in render(items):
        console.print(line, markup=False, highlight=False, soft_wrap=True)
    return 0 if items and all(i.ok for i in items) else 1
