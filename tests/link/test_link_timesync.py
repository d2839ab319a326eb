"""ClockSync on simulated TIMESYNC round trips with known clock offset and link delays.

The NTP-like estimate ``offset = tv - (t0 + rtt / 2)`` is exact on a symmetric path and off by half
the asymmetry otherwise; the loopback fake autopilot (test_link_vehicle.py) has next to no delay,
so only a simulated slow link tells a right estimate from a wrong one.
"""

from __future__ import annotations

import pytest

from link.timesync import ClockSync

NS = 1_000_000_000
OFFSET_S = 1234.5  # vehicle boot clock minus local clock


def round_trip(sync: ClockSync, t0_s: float, up_s: float, down_s: float) -> None:
    """One TIMESYNC exchange sent at local ``t0_s``, ``up_s`` to the vehicle and ``down_s`` back."""
    ts1 = int(t0_s * NS)
    sync.request_sent(ts1)
    tc1 = int((t0_s + up_s + OFFSET_S) * NS)  # the vehicle's clock when it answers
    assert sync.on_response(tc1, ts1, int((t0_s + up_s + down_s) * NS))


@pytest.mark.parametrize("delay_s", [0.02, 0.15, 0.4])
def test_a_symmetric_slow_link_gives_the_exact_offset_and_half_the_round_trip(delay_s: float) -> None:
    sync = ClockSync()
    for k in range(5):
        round_trip(sync, 10.0 + k, delay_s, delay_s)
    assert sync.offset_s == pytest.approx(OFFSET_S, abs=1e-6)
    assert sync.round_trip_s == pytest.approx(2 * delay_s, abs=1e-6)
    assert sync.link_delay_s == pytest.approx(delay_s, abs=1e-6)
    assert sync.to_local_time(20.0 + OFFSET_S) == pytest.approx(20.0, abs=1e-6)


def test_an_asymmetric_link_errs_by_at_most_half_the_asymmetry() -> None:
    up_s, down_s = 0.05, 0.25
    sync = ClockSync()
    round_trip(sync, 10.0, up_s, down_s)
    assert sync.offset_s is not None
    assert abs(sync.offset_s - OFFSET_S) <= abs(down_s - up_s) / 2 + 1e-6


def test_replies_to_requests_never_sent_are_ignored() -> None:
    sync = ClockSync()
    assert not sync.on_response(5 * NS, 7 * NS, 8 * NS)
    assert sync.offset_s is None and sync.to_local_time(3.0) is None
