"""Plant models: integration accuracy, hover equilibrium, rotor saturation, yaw priority, ground."""

import math

import numpy as np
import pytest

from autopilot.control.params import QuadParams
from sitl.physics import (
    ACT_MOMENT,
    ACT_N,
    ACT_U1,
    Q_N,
    Q_POS,
    Q_VEL,
    dryden_gust,
    mix,
    paper_disturbance,
    quad_step,
)

QUAD = QuadParams()
PLANT = QUAD.model_vector(2.5, 1.75)


def _fly(dt, duration, moment=(0.02, -0.015, 0.004), u1=None):
    x = np.zeros(Q_N)
    x[Q_POS + 2] = -10.0
    act = np.zeros(ACT_N)
    work = np.zeros((5, Q_N))
    mix(QUAD.mass * QUAD.gravity * 1.1 if u1 is None else u1, np.array(moment), PLANT, act)
    for _ in range(round(duration / dt)):
        quad_step(x, act, PLANT, np.zeros(3), math.inf, dt, work)
    return x


def test_rk4_at_1khz_matches_a_100khz_reference():
    coarse = _fly(1e-3, 0.5)
    fine = _fly(1e-5, 0.5)
    assert np.max(np.abs(coarse - fine)) < 1e-6


def test_hover_thrust_holds_altitude():
    x = _fly(1e-3, 2.0, moment=(0.0, 0.0, 0.0), u1=QUAD.mass * QUAD.gravity)
    assert abs(x[Q_POS + 2] + 10.0) < 1e-9 and np.all(np.abs(x[Q_VEL:Q_VEL + 3]) < 1e-9)


def test_mixer_saturates_rotors_and_drops_yaw_first():
    act = np.zeros(ACT_N)
    t_max = QUAD.max_total_thrust / 4
    mix(QUAD.mass * QUAD.gravity, np.array([10.0, 0.0, 5.0]), PLANT, act)  # impossible roll and yaw demands
    assert act[ACT_MOMENT] == pytest.approx(QUAD.arm_length * 2 * (QUAD.mass * QUAD.gravity / 4), rel=1e-9)
    assert act[ACT_MOMENT + 2] == 0.0  # no yaw left once roll saturates both side rotors
    assert 0.0 <= act[ACT_U1] <= 4 * t_max
    mix(QUAD.mass * QUAD.gravity, np.array([0.0, 0.0, 0.05]), PLANT, act)  # feasible yaw passes unchanged
    assert act[ACT_MOMENT + 2] == pytest.approx(0.05)


def test_ground_contact_holds_a_landed_vehicle():
    x = np.zeros(Q_N)
    act = np.zeros(ACT_N)
    work = np.zeros((5, Q_N))
    mix(0.5 * QUAD.mass * QUAD.gravity, np.zeros(3), PLANT, act)
    for _ in range(100):
        resting = quad_step(x, act, PLANT, np.zeros(3), 0.0, 1e-3, work)
    assert resting and x[Q_POS + 2] == 0.0 and x[Q_VEL + 2] == 0.0


def test_paper_disturbance_shape():
    t = np.array([0.0, 39.99, 40.0, 40.5, 41.0, 45.0])
    d = paper_disturbance(t)
    assert d[0] == 0.0 and d[1] == 0.0
    assert d[2] == pytest.approx(0.5 * math.sin(20.0))
    assert d[3] == pytest.approx(1.0 + 0.5 * math.sin(20.25))
    assert d[4] == pytest.approx(2.0 + 0.5 * math.sin(20.5))
    assert d[5] == pytest.approx(2.0 + 0.5 * math.sin(22.5))


def test_dryden_gust_is_seeded_and_has_the_requested_intensity():
    # 200 s of a process with a 1 s correlation time: the sample std is within ~15 % of sigma
    a = dryden_gust(200000, 1e-3, np.random.default_rng(7), sigma=1.0, length_scale=5.0, airspeed=5.0, drag_per_s=1.0)
    b = dryden_gust(200000, 1e-3, np.random.default_rng(7), sigma=1.0, length_scale=5.0, airspeed=5.0, drag_per_s=1.0)
    np.testing.assert_array_equal(a, b)
    assert 0.8 < np.std(a[:, 0]) < 1.2
    assert 0.4 < np.std(a[:, 2]) < 0.6
