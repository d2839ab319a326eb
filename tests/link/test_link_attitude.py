"""link's attitude conversions (pymavlink's QuaternionBase) agree with autopilot.control.rotation.

link may not import the control code, so it converts with pymavlink; the companion feeds link's attitude
samples to the control laws, so both must use the same conventions: Hamilton (w, x, y, z), aerospace Z-Y-X
Euler angles, body FRD -> NED.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from autopilot.control import rotation
from link.telemetry import _euler_of_quaternion, _quaternion_of_euler, _rotate

angle = st.floats(-math.pi, math.pi)
pitch_off_gimbal_lock = st.floats(-math.pi / 2 + 0.01, math.pi / 2 - 0.01)
component = st.floats(-10.0, 10.0)
vector = st.tuples(component, component, component)


@given(angle, st.floats(-math.pi / 2, math.pi / 2), angle)
def test_euler_to_quaternion_matches_control(roll: float, pitch: float, yaw: float) -> None:
    assert _quaternion_of_euler(roll, pitch, yaw) == pytest.approx(
        rotation.euler_to_quaternion(roll, pitch, yaw), abs=1e-12
    )


@given(angle, pitch_off_gimbal_lock, angle)
def test_quaternion_to_euler_matches_control(roll: float, pitch: float, yaw: float) -> None:
    q = rotation.euler_to_quaternion(roll, pitch, yaw)
    assert _euler_of_quaternion(q) == pytest.approx(rotation.quaternion_to_euler(q), abs=1e-9)
    assert _euler_of_quaternion(q) == pytest.approx((roll, pitch, yaw), abs=1e-6)


@given(angle, pitch_off_gimbal_lock, angle, vector)
def test_rotate_is_body_to_ned(roll: float, pitch: float, yaw: float, v: tuple[float, float, float]) -> None:
    q = rotation.euler_to_quaternion(roll, pitch, yaw)
    assert rotation.ned_to_body((roll, pitch, yaw), _rotate(q, v)) == pytest.approx(v, abs=1e-9)


def test_yaw_east_turns_body_forward_to_east() -> None:
    q = _quaternion_of_euler(0.0, 0.0, math.pi / 2)
    assert _rotate(q, (1.0, 0.0, 0.0)) == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)


def test_received_quaternions_are_normalized_and_unusable_ones_give_nan() -> None:
    w, x, y, z = _quaternion_of_euler(0.1, -0.2, 1.5)
    assert _euler_of_quaternion((2 * w, 2 * x, 2 * y, 2 * z)) == pytest.approx((0.1, -0.2, 1.5))
    for unusable in ((0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 0.0), (math.inf, 0.0, 0.0, 0.0)):
        assert all(math.isnan(c) for c in _euler_of_quaternion(unusable))
        assert all(math.isnan(c) for c in _rotate(unusable, (1.0, 2.0, 3.0)))
    assert all(math.isnan(c) for c in _quaternion_of_euler(math.nan, 0.0, 0.0))
