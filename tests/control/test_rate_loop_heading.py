"""The onboard cascade tilts the thrust axis by the setpoint's roll and pitch about the vehicle's current
heading, as the companion computes them ((50)-(52) with its measured yaw; the SMC law tracks them so)."""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.rate_loop import OS_N, OnboardAttitudeGains, attitude_rate_setpoint


def _rate_sp(heading: float, sp_yaw: float) -> np.ndarray:
    gains = OnboardAttitudeGains(yaw_p=1e-9, yaw_i=0.0).pack()  # tilt only: no yaw in the rate setpoint
    q = np.array([math.cos(0.5 * heading), 0.0, 0.0, math.sin(0.5 * heading)])  # level, at `heading`
    out = np.zeros(3)
    attitude_rate_setpoint(q, np.array([0.3, 0.0, sp_yaw]), np.zeros(3), gains, np.zeros(OS_N), 0.001, False, out)
    return out


def test_roll_setpoint_rolls_about_the_current_heading_whatever_the_yaw_error():
    for heading in (0.0, 1.2, -2.5):
        for sp_yaw in (0.0, heading, heading + 1.0):
            out = _rate_sp(heading, sp_yaw)
            assert out[0] > 1.0, (heading, sp_yaw, out)  # a roll ...
            assert abs(out[1]) < 1e-6 and abs(out[2]) < 1e-6, (heading, sp_yaw, out)  # ... and only a roll
