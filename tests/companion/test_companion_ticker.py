"""The ticker's waits are in companion time: a condition that never holds fails after its timeout.

A simulated clock (``sleep_until`` jumps to the deadline) drives the real ``Ticker``, so the test
takes no wall time and its bounds follow from ``timeout_s`` and the tick period alone.
"""

from __future__ import annotations

import asyncio

import pytest

from autopilot.companion.errors import FlightError
from autopilot.companion.ticker import Ticker

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(30)]

DT = 0.01  # s, the loop period


class SimulatedClock:
    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        return self.t

    async def sleep_until(self, t: float) -> None:
        for _ in range(10):  # let whoever a tick woke run first, as the slack of a real period does
            await asyncio.sleep(0)
        self.t = max(self.t, t)


async def test_wait_until_fails_after_its_timeout_of_companion_time() -> None:
    clock = SimulatedClock()
    ticks: list[float] = []
    ticker = Ticker(clock, DT, ticks.append, lambda: ())
    task = ticker.start()
    timeout_s = 0.5
    started = clock.now()
    try:
        with pytest.raises(FlightError, match=r"timed out after 0\.5 s waiting for never"):
            try:
                await asyncio.wait_for(ticker.wait_until(lambda: False, timeout_s, "never"), timeout=10.0)
            finally:
                waited = clock.now() - started
    finally:
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
    # not before the timeout, and no more than a couple of ticks after it
    assert timeout_s <= waited <= timeout_s + 3 * DT
    assert len(ticks) >= timeout_s / DT


async def test_wait_until_returns_on_the_first_tick_the_condition_holds() -> None:
    clock = SimulatedClock()
    ticker = Ticker(clock, DT, lambda t: None, lambda: ())
    task = ticker.start()
    release_at = clock.now() + 0.2
    try:
        await asyncio.wait_for(ticker.wait_until(lambda: clock.now() >= release_at, 1.0, "release"), timeout=10.0)
    finally:
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
    assert release_at <= clock.now() <= release_at + 2 * DT
