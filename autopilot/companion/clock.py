"""The companion's time: one clock object the loop schedules on and stamps telemetry with.

``Clock.now()`` is seconds since the clock started; ``await clock.sleep_until(t)`` returns at
companion time ``t`` (immediately when it is past); ``await clock.sleep(s)`` waits ``s`` of
companion time without driving it (the vehicle handles' timers: ``link.clock.LinkClock``).  The
loop computes its deadlines as ``t0 + k * period`` and sleeps until them, so it never drifts.
``RealTimeClock`` follows the monotonic wall clock (real vehicles); the bundled SITL's clocks follow its simulation time
(``autopilot.companion.bundled``: ``SimulationClock``, ``LockstepClock``).  Nothing else in the
companion reads wall time for its logic (wall time is only measured, for the timing statistics).
"""

from __future__ import annotations

import asyncio
import time
from typing import Protocol


class Clock(Protocol):
    unix_epoch_s: float  # Unix time at companion time 0 (stamps the .tlog records)

    def now(self) -> float:
        """Companion time, seconds."""

    async def sleep_until(self, t: float) -> None:
        """Return at companion time ``t``."""

    async def sleep(self, seconds: float) -> None:
        """Return ``seconds`` of companion time from now (link's timers; never drives a lockstep clock)."""


class RealTimeClock:
    """Monotonic wall time.

    ``sleep_until`` sleeps in the event loop until ``spin_s`` (wall) before the deadline, then
    yields to the loop until the deadline passes: epoll's millisecond timeout alone wakes up to
    1 ms late, the spin keeps the wake-up within tens of microseconds while other tasks still run.
    """

    def __init__(self, spin_s: float = 0.002) -> None:
        self.spin_s = spin_s
        self._wall0 = time.monotonic()
        self.unix_epoch_s = time.time()

    def now(self) -> float:
        return time.monotonic() - self._wall0

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(seconds)

    async def sleep_until(self, t: float) -> None:
        wall_deadline = self._wall0 + t
        remaining = wall_deadline - time.monotonic()
        if remaining > self.spin_s:
            await asyncio.sleep(remaining - self.spin_s)
        while time.monotonic() < wall_deadline:  # noqa: ASYNC110 - spin the last sub-millisecond, as sleep overshoots
            await asyncio.sleep(0)
