"""The time link's timers run on: ``now()`` and ``sleep(seconds)``, injectable.

Everything in link that waits -- command ACK timeouts and retransmissions, the TIMESYNC period,
the link watchdog, setpoint re-sends, ``wait_for`` timeouts -- waits on a :class:`LinkClock`.
The default, :class:`WallClock`, is the monotonic wall clock and asyncio's timers.  A simulation
passes its own clock (e.g. one whose ``sleep`` returns when simulation time reaches the deadline),
so that with it every datagram link sends is a function of simulation time only: a lockstep run
is then repeatable bit for bit.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from typing import Protocol, TypeVar, runtime_checkable

__all__ = ["FunctionClock", "LinkClock", "WallClock", "as_link_clock", "within"]

_T = TypeVar("_T")


@runtime_checkable
class LinkClock(Protocol):
    """Seconds on some monotonic clock, and a sleep on that clock."""

    def now(self) -> float: ...

    async def sleep(self, seconds: float) -> None: ...


class WallClock:
    """``time.monotonic`` and ``asyncio.sleep``."""

    def now(self) -> float:
        return time.monotonic()

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(seconds)


class FunctionClock:
    """``now`` from a callable (seconds), sleeping on asyncio's timers (wall time)."""

    def __init__(self, now: Callable[[], float]) -> None:
        self.now = now

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(seconds)


def as_link_clock(clock: LinkClock | Callable[[], float]) -> LinkClock:
    """``clock`` as a :class:`LinkClock`: a bare callable keeps wall-time sleeps."""
    if isinstance(clock, LinkClock):
        return clock
    return FunctionClock(clock)


async def within(clock: LinkClock, awaitable: Awaitable[_T], timeout: float | None) -> _T:
    """``await awaitable``, raising ``TimeoutError`` after ``timeout`` seconds of ``clock`` (None: no limit)."""
    if timeout is None:
        return await awaitable
    if isinstance(clock, (WallClock, FunctionClock)):
        async with asyncio.timeout(timeout):
            return await awaitable
    task = asyncio.ensure_future(awaitable)
    timer = asyncio.ensure_future(clock.sleep(timeout))
    try:
        await asyncio.wait((task, timer), return_when=asyncio.FIRST_COMPLETED)
    finally:
        timer.cancel()
        if not task.done():
            task.cancel()
    if task.done() and not task.cancelled():
        return task.result()
    raise TimeoutError
