"""The telemetry gates (link.gates) on hand-built samples: each rule, its default, what it remembers."""

from __future__ import annotations

import math

import pytest

from link import Attitude, PositionNed, Sample
from link.gates import TelemetryGate, TelemetryLimits

BOOT_LEAD_S = 1000.0  # vehicle boot clock minus the local clock


def position(t: float, p=(0.0, 0.0, -5.0), v=(0.0, 0.0, 0.0), boot_ms: int | None = None) -> PositionNed:
    stamp = round((t + BOOT_LEAD_S) * 1e3) if boot_ms is None else boot_ms
    return PositionNed(received_at=t, time_boot_ms=stamp, position=p, velocity=v, source="LOCAL_POSITION_NED")


def attitude(t: float, roll=0.0, pitch=0.0, yaw=0.0, rates=(0.0, 0.0, 0.0), boot_ms: int | None = None) -> Attitude:
    stamp = round((t + BOOT_LEAD_S) * 1e3) if boot_ms is None else boot_ms
    return Attitude(received_at=t, time_boot_ms=stamp, quaternion=(1.0, 0.0, 0.0, 0.0), roll=roll, pitch=pitch,
                    yaw=yaw, body_rates=rates)


def test_non_finite_samples_are_rejected() -> None:
    gate = TelemetryGate()
    assert gate.check(position(0.0, p=(math.nan, 0.0, 0.0))) == "non_finite"
    assert gate.check(attitude(0.0, pitch=math.inf)) == "non_finite"


@pytest.mark.parametrize("sample", [
    position(0.0, p=(3e38, 3e38, 3e38)),  # finite as a float32, nowhere near a vehicle
    position(0.0, v=(25.0, 20.0, 0.0)),  # 32 m/s > 30 m/s
    attitude(0.0, roll=math.radians(70.0), pitch=math.radians(70.0)),  # tilt 83.3 deg
    attitude(0.0, roll=0.2, pitch=math.radians(81.0)),
    attitude(0.0, yaw=3e38),  # cos(3e38) is some number: angles must be angles
    attitude(0.0, rates=(0.0, 0.0, 31.0)),
])
def test_samples_outside_the_envelope_are_rejected(sample: Sample) -> None:
    assert TelemetryGate().check(sample) == "envelope"


def test_inside_the_envelope_samples_are_accepted() -> None:
    gate = TelemetryGate()
    assert gate.check(position(0.0, p=(5_000.0, -300.0, -120.0), v=(20.0, 20.0, -5.0))) is None  # 28.7 m/s
    assert gate.check(attitude(0.0, roll=math.radians(50.0), pitch=math.radians(50.0), yaw=-math.pi)) is None  # 65.6


def test_limits_are_configurable() -> None:
    gate = TelemetryGate(TelemetryLimits(max_speed_mps=5.0, max_tilt_deg=30.0))
    assert gate.check(position(0.0, v=(6.0, 0.0, 0.0))) == "envelope"
    assert gate.check(attitude(0.0, roll=math.radians(35.0))) == "envelope"


def test_a_position_jump_is_bounded_by_velocity_acceleration_and_age() -> None:
    gate = TelemetryGate()
    assert gate.check(position(0.0, v=(10.0, 0.0, 0.0))) is None
    # 10 ms later: 10 m/s * 0.01 s + 30 / 2 * 0.01^2 + 0.5 m margin = 0.6015 m
    assert gate.check(position(0.01, p=(0.70, 0.0, -5.0), v=(10.0, 0.0, 0.0))) == "jump"
    assert gate.check(position(0.01, p=(0.60, 0.0, -5.0), v=(10.0, 0.0, 0.0))) is None
    # the bound grows with the age of the last accepted sample: 0.5 s later 5 + 3.75 + 0.5 m
    assert gate.check(position(0.51, p=(9.8, 0.0, -5.0), v=(10.0, 0.0, 0.0))) is None


def test_a_velocity_step_is_bounded_by_the_acceleration_limit() -> None:
    gate = TelemetryGate()
    assert gate.check(position(0.0)) is None
    assert gate.check(position(0.01, v=(2.4, 0.0, 0.0))) == "jump"  # > 30 m/s^2 * 0.01 s + 2 m/s
    assert gate.check(position(0.01, v=(2.2, 0.0, 0.0))) is None


def test_time_boot_going_backwards_for_its_message_type_is_rejected() -> None:
    gate = TelemetryGate()
    assert gate.check(attitude(1.0)) is None
    assert gate.check(attitude(1.01, boot_ms=round((0.99 + BOOT_LEAD_S) * 1e3))) == "clock"  # reordered, older
    assert gate.check(position(1.02, boot_ms=round((0.99 + BOOT_LEAD_S) * 1e3))) is None  # another type's own order


def test_a_timestamp_off_the_vehicle_clock_by_more_than_a_second_is_rejected() -> None:
    gate = TelemetryGate()
    for k in range(10):
        assert gate.check(attitude(k * 0.01)) is None
    assert gate.check(attitude(0.10, boot_ms=0xFFFFFFF0)) == "clock"  # the timestamp bomb
    assert gate.check(attitude(0.11, boot_ms=round((1.3 + BOOT_LEAD_S) * 1e3))) == "clock"  # 1.2 s ahead
    assert gate.check(attitude(0.12, boot_ms=round((0.9 + BOOT_LEAD_S) * 1e3))) is None  # 0.78 s ahead: a skew
    assert gate.check(Sample(received_at=0.13, time_boot_ms=5)) == "clock"  # any stamped message


def test_a_vehicle_clock_that_restarted_is_taken_after_a_second_of_rejections() -> None:
    gate = TelemetryGate()
    assert gate.check(attitude(10.0)) is None
    rebooted = [attitude(10.0 + 0.125 * k, boot_ms=125 * k) for k in range(1, 12)]
    verdicts = [gate.check(sample) for sample in rebooted]
    assert verdicts[:9] == ["clock"] * 9  # 1 s of rejections (from 10.125 s to 11.125 s)
    assert verdicts[9:] == [None, None] and gate.clock_resets == 1


def test_only_accepted_samples_become_the_reference() -> None:
    gate = TelemetryGate()
    assert gate.check(position(0.0)) is None
    for k in range(1, 14):  # the telemetry bomb, 13 frames
        assert gate.check(position(0.004 * k, p=(3e38, 3e38, 3e38))) == "envelope"
    assert gate.check(position(0.06, p=(0.1, 0.0, -5.0))) is None
