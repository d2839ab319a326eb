"""Delay compensation's prediction (autopilot.control.loop.predict_measurements) is exact kinematics.

Over a horizon h with the commanded acceleration a held constant, a measured state (p, v, yaw, yaw
rate) moves to p + v h + a h^2 / 2, v + a h, yaw + yaw_rate h.  The reference here is an
independent fine-step integration of that motion, not the closed form.
"""

import numpy as np
import pytest

from autopilot.control.loop import M_EUL, M_N, M_POS, M_RATE, M_VEL, predict_measurements


def integrate(p, v, a, h, steps=20000):
    """Constant-acceleration motion by the midpoint rule in ``steps`` steps (exact for constant a)."""
    dt = h / steps
    p, v = np.array(p, float), np.array(v, float)
    for _ in range(steps):
        p = p + (v + 0.5 * a * dt) * dt
        v = v + a * dt
    return p, v


@pytest.mark.parametrize("horizon", [0.04, 0.25, 1.0])
def test_prediction_carries_position_velocity_and_heading_over_the_horizon(horizon):
    meas = np.zeros((2, M_N))
    meas[0, M_POS:M_POS + 3], meas[0, M_VEL:M_VEL + 3] = (1.0, -2.0, -5.0), (0.5, 1.5, -0.2)
    meas[1, M_POS:M_POS + 3], meas[1, M_VEL:M_VEL + 3] = (-3.0, 0.5, 0.0), (-1.0, 0.0, 0.0)
    meas[:, M_EUL + 2], meas[:, M_RATE + 2] = (0.3, -1.2), (0.4, -0.7)
    acc = np.array([[2.0, -1.0, 0.8], [0.0, 3.0, 0.0]])
    out = np.zeros_like(meas)
    predict_measurements(meas, acc, horizon, out)
    for v in range(2):
        p, vel = integrate(meas[v, M_POS:M_POS + 3], meas[v, M_VEL:M_VEL + 3], acc[v], horizon)
        np.testing.assert_allclose(out[v, M_POS:M_POS + 3], p, atol=1e-9)
        np.testing.assert_allclose(out[v, M_VEL:M_VEL + 3], vel, atol=1e-9)
        assert out[v, M_EUL + 2] == pytest.approx(meas[v, M_EUL + 2] + meas[v, M_RATE + 2] * horizon, abs=1e-12)
    # the position error of a prediction that drops or doubles the acceleration term would be a h^2 / 2
    assert np.max(np.abs(acc)) * horizon**2 / 2 > 1e-4


def test_a_zero_horizon_predicts_the_measurement_itself():
    meas = np.arange(M_N, dtype=float)[None, :]
    out = np.zeros_like(meas)
    predict_measurements(meas, np.ones((1, 3)), 0.0, out)
    np.testing.assert_array_equal(out, meas)
