"""Attitude/thrust extraction (48)-(54), attitude SMC, PID cascade, UGV (72)+(74), trajectories."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.control.attitude import attitude_smc
from autopilot.control.params import PAPER_ATTITUDE, PidGains, QuadParams, ThrustLimits, UgvGains, UgvParams
from autopilot.control.pid import pid_cascade
from autopilot.control.position import LIM_N, LIM_THRUST_MAX, LIM_THRUST_MIN, LIM_TILT_MAX, thrust_attitude
from autopilot.control.trajectory import Spiral, WaypointPath
from autopilot.control.ugv import UGV_STATE_N, ugv_control
from sitl.physics import R_HEADING, R_N, R_SPEED, R_X, R_Y, R_YAW_RATE, rover_step

QUAD = QuadParams()
MODEL = QUAD.model_vector()
LIMITS = ThrustLimits()


def _limits(tl=LIMITS):
    lim = np.zeros(LIM_N)
    lim[LIM_TILT_MAX] = tl.tilt_max
    lim[LIM_THRUST_MIN] = tl.thrust_min_normalized
    lim[LIM_THRUST_MAX] = tl.thrust_max_normalized
    return lim


def _realised_acceleration(roll, pitch, yaw, u1):
    """NED acceleration of the airframe (1)-(3) for attitude and thrust."""
    sf, cf = math.sin(roll), math.cos(roll)
    st_, ct = math.sin(pitch), math.cos(pitch)
    sp, cp = math.sin(yaw), math.cos(yaw)
    k = u1 / QUAD.mass
    return np.array([-(cp * st_ * cf + sp * sf) * k, -(sp * st_ * cf - cp * sf) * k, QUAD.gravity - ct * cf * k])


@settings(max_examples=200)
@given(st.floats(-4, 4), st.floats(-4, 4), st.floats(-4, 4), st.floats(-math.pi, math.pi))
def test_extraction_realises_feasible_accelerations_exactly(ax, ay, az, yaw):
    acc = np.array([ax, ay, az])
    out = np.zeros(3)
    u1 = thrust_attitude(acc, yaw, MODEL, _limits(), out)
    assert out[2] == pytest.approx(u1 / QUAD.max_total_thrust)
    np.testing.assert_allclose(_realised_acceleration(out[0], out[1], yaw, u1), acc, atol=1e-9)


@settings(max_examples=300)
@given(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-10, 10))
def test_extraction_respects_tilt_and_thrust_limits_for_any_demand(ax, ay, az, yaw):
    tl = ThrustLimits()
    out = np.zeros(3)
    u1 = thrust_attitude(np.array([ax, ay, az]), yaw, MODEL, _limits(tl), out)
    assert np.all(np.isfinite(out)) and math.isfinite(u1)
    tilt = math.acos(min(1.0, math.cos(out[0]) * math.cos(out[1])))
    assert tilt <= tl.tilt_max + 1e-9
    assert tl.thrust_min_normalized - 1e-12 <= out[2] <= tl.thrust_max_normalized + 1e-12


def test_extraction_signs_follow_ned_frd():
    out = np.zeros(3)
    thrust_attitude(np.array([2.0, 0.0, 0.0]), 0.0, MODEL, _limits(), out)
    assert out[1] < 0 and abs(out[0]) < 1e-12  # north: nose down
    thrust_attitude(np.array([0.0, 2.0, 0.0]), 0.0, MODEL, _limits(), out)
    assert out[0] > 0 and abs(out[1]) < 1e-12  # east: right roll
    thrust_attitude(np.array([0.0, 0.0, 0.0]), 0.0, MODEL, _limits(), out)
    assert out[2] == pytest.approx(QUAD.hover_thrust_normalized)


@given(st.lists(st.floats(-1e3, 1e3), min_size=12, max_size=12))
def test_attitude_smc_moments_are_finite(values):
    v = np.array(values)
    state = np.zeros((3, 2))
    moment = np.zeros(3)
    attitude_smc(v[0:3], v[3:6], v[6], v[7:10], np.append(v[10:12], 0.0), np.zeros(3), state,
                 PAPER_ATTITUDE.pack(), MODEL, 1e-3, True, moment)
    assert np.all(np.isfinite(moment))


def test_pid_cascade_feeds_reference_acceleration_forward_when_on_track():
    state = np.zeros((3, 2))
    acc = np.zeros(3)
    ref_acc = np.array([0.3, -0.2, 0.1])
    pid_cascade(np.ones(3), np.zeros(3), np.ones(3), np.zeros(3), ref_acc, state, PidGains().pack(), 0.01, True, acc)
    np.testing.assert_allclose(acc, ref_acc)


def test_ugv_tracks_a_moving_point_with_the_paper_model():
    """(72)+(74) on the (70)-(71) plant: a point moving at 1 m/s along a circle is caught and held."""
    params = UgvParams().pack()
    gains = UgvGains().pack()
    x = np.zeros(R_N)
    x[R_X], x[R_Y] = -1.0, 0.5
    state = np.zeros(UGV_STATE_N)
    out = np.zeros(2)
    work = np.zeros((5, R_N))
    dt, ctrl_every = 1e-3, 10
    radius, w = 5.0, 0.2
    errors = []
    for k in range(30000):
        t = k * dt
        ref = np.array([radius * math.sin(w * t), radius * (1 - math.cos(w * t))])
        ref_vel = np.array([radius * w * math.cos(w * t), radius * w * math.sin(w * t)])
        if k % ctrl_every == 0:
            h = x[R_HEADING]
            pos = np.array([x[R_X], x[R_Y]])
            ugv_control(pos, h, x[R_SPEED], x[R_YAW_RATE], ref, ref_vel, state, params, gains, ctrl_every * dt, True,
                        out)
        rover_step(x, out[0], out[1], params, np.zeros(3), dt, work)
        errors.append(math.hypot(ref[0] - x[R_X], ref[1] - x[R_Y]))
    assert max(errors[-5000:]) < 0.02, max(errors[-5000:])


def _finite_difference_check(traj, times, tol_v, tol_a):
    h = 1e-5
    s = traj.evaluate(times)
    sp, sm = traj.evaluate(times + h), traj.evaluate(times - h)
    np.testing.assert_allclose((sp.pos - sm.pos) / (2 * h), s.vel, atol=tol_v)
    np.testing.assert_allclose((sp.vel - sm.vel) / (2 * h), s.acc, atol=tol_a)
    np.testing.assert_allclose((sp.yaw - sm.yaw) / (2 * h), s.yaw_rate, atol=tol_v)


def test_spiral_is_the_paper_reference_in_ned_with_analytic_derivatives():
    sp = Spiral()
    s = sp.at(45.0)
    assert s.pos[0] == pytest.approx([0.1 * 45 * math.sin(45), 0.1 * 45 * math.cos(45), -45.0])
    _finite_difference_check(Spiral(yaw_rate=0.3), np.linspace(0.5, 59.5, 50), 1e-6, 1e-5)


def test_waypoint_path_is_c2_and_passes_through_its_waypoints():
    pts = [[0, 0, -2], [10, 0, -2], [10, 8, -4], [0, 8, -4]]
    path = WaypointPath(pts, speed=2.0, yaws=[0, 0, 1.57, 3.14])
    knots = path.evaluate(path.times)
    np.testing.assert_allclose(knots.pos, pts, atol=1e-9)
    _finite_difference_check(path, np.linspace(0.01, path.duration - 0.01, 200), 1e-5, 1e-4)
    # continuity across knots
    for tk in path.times[1:-1]:
        a, b = path.evaluate(np.array([tk - 1e-7])), path.evaluate(np.array([tk + 1e-7]))
        np.testing.assert_allclose(a.acc, b.acc, atol=1e-4)
