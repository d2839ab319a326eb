"""Fault injection on a vehicle's link, one ``FaultyChannel`` per direction (off by default).

Per datagram, drawn from a seeded RNG: loss, duplication, a delay of ``latency_s`` plus a uniform
jitter in [0, ``jitter_s``], and reordering (the datagram is held back until the next one has
passed, at most ``REORDER_HOLD_S``: it is overtaken).  Delays are simulation time and take effect
at tick boundaries, so in a lockstep mode the same seed gives the same faults.
"""

from __future__ import annotations

import heapq
import random
from dataclasses import dataclass
from typing import Generic, TypeVar

REORDER_HOLD_S = 0.01

T = TypeVar("T")


@dataclass(frozen=True)
class Faults:
    """Faults of one direction."""

    loss: float = 0.0  # probability a datagram is dropped
    latency_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0  # probability a datagram is delivered twice
    reorder: float = 0.0  # probability a datagram is overtaken by the next one

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {getattr(self, name)}")
        for name in ("latency_s", "jitter_s"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    @property
    def active(self) -> bool:
        return any((self.loss, self.latency_s, self.jitter_s, self.duplicate, self.reorder))


@dataclass(frozen=True)
class LinkFaults:
    """Faults of both directions of a vehicle's link."""

    uplink: Faults = Faults()  # to the vehicle
    downlink: Faults = Faults()  # from the vehicle

    @classmethod
    def both(cls, faults: Faults) -> LinkFaults:
        return cls(uplink=faults, downlink=faults)


@dataclass
class ChannelStats:
    passed: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0


class FaultyChannel(Generic[T]):
    """Datagrams go in with ``push``; ``release`` hands out those whose delivery time has come."""

    def __init__(self, faults: Faults, seed: str) -> None:
        self.faults = faults
        self.stats = ChannelStats()
        self._rng = random.Random(seed)
        self._queue: list[tuple[int, int, T]] = []
        self._order = 0
        self._held: tuple[int, T] | None = None  # (latest release time, datagram) waiting to be overtaken

    def _enqueue(self, due_us: int, item: T) -> None:
        self._order += 1
        heapq.heappush(self._queue, (due_us, self._order, item))

    def push(self, now_us: int, item: T) -> None:
        f = self.faults
        rng = self._rng
        self.stats.passed += 1
        if f.loss and rng.random() < f.loss:
            self.stats.dropped += 1
            return
        copies = 1
        if f.duplicate and rng.random() < f.duplicate:
            self.stats.duplicated += 1
            copies = 2
        for _ in range(copies):
            due = now_us + round((f.latency_s + (rng.uniform(0.0, f.jitter_s) if f.jitter_s else 0.0)) * 1e6)
            if self._held is None and f.reorder and rng.random() < f.reorder:
                self.stats.reordered += 1
                self._held = (due + round(REORDER_HOLD_S * 1e6), item)
                continue
            self._enqueue(due, item)
            if self._held is not None:  # overtaken: it follows this datagram
                self._enqueue(due, self._held[1])
                self._held = None

    def release(self, now_us: int) -> list[T]:
        if self._held is not None and self._held[0] <= now_us:
            self._enqueue(*self._held)
            self._held = None
        out: list[T] = []
        queue = self._queue
        while queue and queue[0][0] <= now_us:
            out.append(heapq.heappop(queue)[2])
        return out
