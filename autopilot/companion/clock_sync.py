"""A vehicle's clock offset from causality bounds, and the age of its telemetry.

``offset = vehicle boot clock - companion clock``.  Every message stamped ``time_boot_ms`` was
stamped before it arrived: ``offset >= t_boot - t_arrival`` (a lower bound; the fastest message
gives the tightest).  A TIMESYNC reply was stamped (``tc1``) after our request left (``ts1``):
``offset <= tc1 - ts1``, and before the reply arrived: ``offset >= tc1 - t_arrival``.  The estimate
is the middle of the tightest bounds of the last few seconds.  Bounds that contradict each other
mean the vehicle stamped its replies early (before it got the request); the telemetry bound is
then the one to trust, as the loop predicts telemetry over its age.

Why not the TIMESYNC round-trip midpoint alone (link.timesync): it assumes the vehicle stamps its
reply halfway through the round trip.  An autopilot that stamps replies at the start of its cycle
and sends telemetry at the end (the bundled SITL: 2 ms ticks) biases it by half a cycle, which at
4.5 m/s is 4.5 mm of position -- the whole tracking error budget at the paper's report time.  The
telemetry bound removes that bias; with symmetric link latency both estimates agree.

Only messages the vehicle handle accepted reach the estimator (``Vehicle.listen``): from its bound
sender, TIMESYNC replies to our own requests, and stamped telemetry that passed link's gates (a
``time_boot_ms`` off the vehicle's clock by more than a second is rejected there, link.gates).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from link import MAVLinkMessage, Sample, Vehicle

WINDOW_S = 5.0  # bounds of the current window (of the previous one until it has both): clock drift, reboots
TIMESYNC_PLAUSIBLE_S = 10.0  # a reply whose ts1 is not a recent time of ours answers someone else
DELAY_SMOOTHING = 0.05


class _Bounds:
    def __init__(self) -> None:
        self.low = -math.inf
        self.high = math.inf


class ClockOffset:
    """Offset of one vehicle's boot clock from the companion clock ``now``; call ``close`` when done."""

    def __init__(self, vehicle: Vehicle, now: Callable[[], float]) -> None:
        self._now = now
        self._current, self._previous = _Bounds(), _Bounds()
        self._window_end = now() + WINDOW_S
        self.delay_s: float | None = None  # smoothed age of LOCAL_POSITION_NED at arrival
        self._stop = vehicle.listen(self._on_message)  # only what passed the binding and the telemetry gates

    def close(self) -> None:
        self._stop()

    @property
    def offset_s(self) -> float | None:
        for bounds in (self._current, self._previous):
            if math.isfinite(bounds.low) and math.isfinite(bounds.high):
                return bounds.low if bounds.high < bounds.low else 0.5 * (bounds.low + bounds.high)
        return None

    def to_local(self, time_boot_ms: int) -> float | None:
        """Companion time of a vehicle boot time (None until both bounds are known)."""
        offset = self.offset_s
        return None if offset is None else time_boot_ms * 1e-3 - offset

    def measured_at(self, sample: Sample) -> float:
        """Companion time at which ``sample`` was measured (its arrival while that is unknown)."""
        local = None if sample.time_boot_ms is None else self.to_local(sample.time_boot_ms)
        return sample.received_at if local is None else local

    def _on_message(self, message: MAVLinkMessage) -> None:
        now = self._now()
        if now > self._window_end:
            self._previous, self._current = self._current, _Bounds()
            self._window_end = now + WINDOW_S
        bounds = self._current
        if message.get_type() == "TIMESYNC":
            if message.tc1 == 0 or abs(now - message.ts1 * 1e-9) > TIMESYNC_PLAUSIBLE_S:
                return
            stamped = message.tc1 * 1e-9
            bounds.high = min(bounds.high, stamped - message.ts1 * 1e-9)
            bounds.low = max(bounds.low, stamped - now)
            return
        time_boot_ms = getattr(message, "time_boot_ms", None)
        if time_boot_ms is None:
            return
        bounds.low = max(bounds.low, time_boot_ms * 1e-3 - now)
        if message.get_type() == "LOCAL_POSITION_NED":
            local = self.to_local(time_boot_ms)
            if local is not None:
                age = now - local
                self.delay_s = age if self.delay_s is None else self.delay_s + DELAY_SMOOTHING * (age - self.delay_s)
