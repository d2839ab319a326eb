"""Vehicle clock offset and link delay estimation.

Method
------
TIMESYNC round trips (NTP-like): we send ``tc1=0, ts1=t0`` (our clock, ns);
the vehicle answers ``tc1=tv`` (its boot clock, ns) with ``ts1`` echoed; on
receipt at ``t1``::

    rtt    = t1 - t0
    offset = tv - (t0 + rtt / 2)     # vehicle clock minus local clock

assuming a symmetric path.  Offset samples are smoothed with an exponential
moving average; a jump of more than ``reset_threshold_s`` (vehicle reboot)
restarts the average.

The one-way delay estimate is an exponential moving average fed by two
kinds of samples: ``rtt / 2`` of every TIMESYNC round trip and, once an
offset is known, the age at arrival of every telemetry message stamped with
``time_boot_ms``: ``received_at - (time_boot - offset)``.  The latter also
contains the autopilot's own queuing delay, which is what a controller
compensating for stale telemetry wants.  Without TIMESYNC replies there is
no absolute reference, so the estimate stays ``None``.
"""

from __future__ import annotations

from collections import deque

__all__ = ["ClockSync"]

_NS = 1e-9


class ClockSync:
    """Smoothed estimates of a vehicle's clock offset and one-way link delay."""

    def __init__(self, *, smoothing: float = 0.1, reset_threshold_s: float = 1.0, max_outstanding: int = 16) -> None:
        self.offset_s: float | None = None
        """Vehicle boot clock minus local clock, seconds."""
        self.link_delay_s: float | None = None
        """Smoothed one-way delay, seconds."""
        self.round_trip_s: float | None = None
        """Most recent TIMESYNC round-trip time, seconds."""
        self._smoothing = smoothing
        self._reset_threshold_s = reset_threshold_s
        self._outstanding: deque[int] = deque(maxlen=max_outstanding)

    def request_sent(self, ts1: int) -> None:
        """Remember a TIMESYNC request sent with ``ts1`` (our clock, ns) so its reply can be matched."""
        self._outstanding.append(ts1)

    def on_response(self, tc1: int, ts1: int, now_ns: int) -> bool:
        """Account for a TIMESYNC reply; ``False`` if ``ts1`` is not one of our requests."""
        if ts1 not in self._outstanding:
            return False
        self._outstanding.remove(ts1)
        rtt_ns = now_ns - ts1
        offset_s = (tc1 - (ts1 + rtt_ns / 2)) * _NS
        if self.offset_s is None or abs(offset_s - self.offset_s) > self._reset_threshold_s:
            self.offset_s = offset_s
        else:
            self.offset_s += self._smoothing * (offset_s - self.offset_s)
        self.round_trip_s = rtt_ns * _NS
        self._add_delay_sample(self.round_trip_s / 2)
        return True

    def on_timestamp(self, vehicle_time_s: float, received_at_s: float) -> None:
        """Account for a telemetry message stamped ``vehicle_time_s`` (boot clock) received at ``received_at_s``."""
        if self.offset_s is not None:
            self._add_delay_sample(received_at_s - (vehicle_time_s - self.offset_s))

    def to_local_time(self, vehicle_time_s: float) -> float | None:
        """A vehicle boot-clock time expressed on the local clock, once the offset is known."""
        return None if self.offset_s is None else vehicle_time_s - self.offset_s

    def _add_delay_sample(self, delay_s: float) -> None:
        if self.link_delay_s is None:
            self.link_delay_s = delay_s
        else:
            self.link_delay_s += self._smoothing * (delay_s - self.link_delay_s)
