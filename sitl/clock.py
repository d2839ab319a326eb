"""Simulation time and the three ways it can be paced (docs/sitl.md, "Clock").

``SimClock`` is the only time the SITL's logic reads: an integer count of ticks, so every
timestamp is exact and a lockstep run is bit-for-bit repeatable.  What advances it is the clock
mode: ``RealTime`` (wall time times ``speedup``), ``Lockstep`` (the owner calls
``SitlServer.advance``), or ``NetworkLockstep`` (setpoints from the peers, one frame per round).
``WallClock`` is the one place wall time is read.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

LOCKSTEP_UNIX_EPOCH_US = 1_700_000_000_000_000  # fixed UTC of boot in lockstep modes (2023-11-14)


@dataclass(frozen=True)
class RealTime:
    """Simulation time follows wall time, ``speedup`` times as fast."""

    speedup: float = 1.0

    def __post_init__(self) -> None:
        if not self.speedup > 0.0:
            raise ValueError(f"speedup must be > 0, got {self.speedup}")


@dataclass(frozen=True)
class Lockstep:
    """Simulation time advances only when the in-process owner awaits ``SitlServer.advance``/``step``."""


@dataclass(frozen=True)
class NetworkLockstep:
    """Simulation time advances one frame of ``frame_s`` once every gating vehicle got a setpoint."""

    frame_s: float = 0.01
    keepalive_s: float = 1.0  # wall period of the boot HEARTBEAT repeat until the first setpoint

    def __post_init__(self) -> None:
        if not self.frame_s > 0.0:
            raise ValueError(f"frame_s must be > 0, got {self.frame_s}")


ClockMode = RealTime | Lockstep | NetworkLockstep


class WallClock:
    """Monotonic wall time and UTC; tests may substitute their own."""

    def monotonic(self) -> float:
        return time.monotonic()

    def process_time(self) -> float:
        return time.process_time()

    def unix_us(self) -> int:
        return time.time_ns() // 1000


class SimClock:
    """Simulation time since boot as a whole number of ticks of ``tick_us`` microseconds."""

    def __init__(self, tick_us: int, unix_epoch_us: int) -> None:
        if tick_us <= 0 or tick_us % 1000:
            raise ValueError(f"the tick must be a positive whole number of milliseconds, got {tick_us} us")
        self.tick_us = tick_us
        self.unix_epoch_us = unix_epoch_us
        self.ticks = 0

    @property
    def tick_s(self) -> float:
        return self.tick_us * 1e-6

    @property
    def now_us(self) -> int:
        return self.ticks * self.tick_us

    @property
    def now_s(self) -> float:
        return self.now_us * 1e-6

    @property
    def boot_ms(self) -> int:
        return self.now_us // 1000

    @property
    def unix_us(self) -> int:
        return self.unix_epoch_us + self.now_us

    def ticks_for(self, seconds: float) -> int:
        return max(0, round(seconds * 1e6 / self.tick_us))
