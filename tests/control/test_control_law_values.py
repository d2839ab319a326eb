"""The laws' values on small hand-built states, against the paper's equations computed by hand.

Each test fixes gains and a state, evaluates one step of a law and compares it with the equation
written out independently here (numpy, no import of the law's helpers), so a changed exponent,
a dropped term or a flipped sign is caught even where the shipped missions hide it.
"""

import math

import numpy as np
import pytest

from autopilot.control import pid, smc, ugv


def signed_power(x: float, p: float) -> float:
    return math.copysign(abs(x) ** p, x) if x != 0.0 else 0.0


# --- (a) the adaptive terminal super-twisting law (19), (22)-(23), (28), (69) -------------------

def sts_gains(*, implicit: float = 0.0) -> np.ndarray:
    g = np.zeros(smc.AXIS_N)
    g[smc.AXIS_K_E], g[smc.AXIS_K_ED], g[smc.AXIS_K_TERM] = 2.0, 1.5, 0.8
    g[smc.AXIS_GAMMA], g[smc.AXIS_GUARD] = 0.6, 0.01
    g[smc.AXIS_KD_SQRT], g[smc.AXIS_KD_INT], g[smc.AXIS_KD_LIN] = 1.2, 0.9, 0.3
    g[smc.AXIS_ZETA], g[smc.AXIS_D_MIN], g[smc.AXIS_D_MAX] = 0.4, -5.0, 5.0
    g[smc.AXIS_ADAPT_LAW], g[smc.AXIS_V_LIMIT], g[smc.AXIS_IMPLICIT] = smc.ADAPT_SLIDING, 10.0, implicit
    g[smc.AXIS_TERMINAL], g[smc.AXIS_TWISTING] = 1.0, 1.0
    return g


@pytest.mark.parametrize("e, e_dot", [(0.3, -0.1), (-0.7, 0.4), (1.6, 1.1)])
def test_super_twisting_output_is_the_papers_law(e, e_dot):
    """u = r'' - (k_e/k_ed) e' - (k_t/k_ed) gamma |e|^(gamma-1) e' - (kd/k_ed) sig(S)^0.5 - (k_lin/k_ed) S + v + D."""
    k_e, k_ed, k_t, gamma, kd_sqrt, kd_int, kd_lin, zeta = 2.0, 1.5, 0.8, 0.6, 1.2, 0.9, 0.3, 0.4
    ref_acc, v0, d0, dt = 0.2, 0.05, -0.1, 0.001
    surface = k_e * e + k_ed * e_dot + k_t * signed_power(e, gamma)  # (19), outside the guard band
    expected_u = (ref_acc - k_e / k_ed * e_dot - k_t / k_ed * gamma * abs(e) ** (gamma - 1.0) * e_dot
                  - kd_sqrt / k_ed * signed_power(surface, 0.5) - kd_lin / k_ed * surface + v0 + d0)  # (22)-(23)
    assert abs(signed_power(surface, 0.5) - signed_power(surface, 0.6)) > 1e-3  # another exponent would show
    state = np.array([v0, d0])
    u, s = smc.sts_axis(e, e_dot, ref_acc, state, sts_gains(), dt, True)
    assert s == pytest.approx(surface, rel=1e-12)
    assert u == pytest.approx(expected_u, rel=1e-12)
    assert state[smc.STATE_V] == pytest.approx(v0 - kd_int / k_ed * math.copysign(1.0, surface) * dt, rel=1e-12)  # (28)
    assert state[smc.STATE_D_HAT] == pytest.approx(d0 - zeta * surface / k_ed * dt, rel=1e-12)  # (69)


def test_implicit_super_twisting_term_is_the_backward_euler_root():
    """With the implicit form, sig(S)^0.5 is replaced by y with S+ + c y = S, y = sig(S+)^0.5."""
    e, e_dot, dt = 0.3, -0.1, 0.01
    g = sts_gains(implicit=1.0)
    surface = 2.0 * e + 1.5 * e_dot + 0.8 * signed_power(e, 0.6)
    c = dt * 1.2
    y = 0.5 * (math.sqrt(c * c + 4.0 * abs(surface)) - c) * math.copysign(1.0, surface)
    assert signed_power(surface - c * y, 0.5) == pytest.approx(y, rel=1e-12)
    u_explicit, _ = smc.sts_axis(e, e_dot, 0.0, np.zeros(2), sts_gains(), dt, False)
    u_implicit, _ = smc.sts_axis(e, e_dot, 0.0, np.zeros(2), g, dt, False)
    assert u_implicit - u_explicit == pytest.approx(-1.2 / 1.5 * (y - signed_power(surface, 0.5)), rel=1e-9)


# --- (b) the PID cascade's velocity integral -----------------------------------------------------

def pid_gains() -> np.ndarray:
    g = np.zeros(pid.PID_INT_LIMIT + 1)
    g[pid.PID_XY_P], g[pid.PID_Z_P] = 0.9, 1.1
    g[pid.PID_XY_VEL_P], g[pid.PID_XY_VEL_I], g[pid.PID_XY_VEL_D] = 1.8, 0.4, 0.0
    g[pid.PID_Z_VEL_P], g[pid.PID_Z_VEL_I], g[pid.PID_Z_VEL_D] = 4.0, 2.0, 0.0
    g[pid.PID_XY_VEL_MAX], g[pid.PID_Z_VEL_MAX], g[pid.PID_INT_LIMIT] = 12.0, 3.0, 100.0
    return g


def test_pid_integral_grows_with_a_constant_error_and_enters_the_output():
    g = pid_gains()
    pos, vel = np.zeros(3), np.zeros(3)
    ref_pos = np.array([0.5, -0.25, -0.4])  # a constant position error, the vehicle at rest
    err = np.array([0.9 * 0.5, 0.9 * -0.25, 1.1 * -0.4])  # velocity error: the P correction
    kp, ki = np.array([1.8, 1.8, 4.0]), np.array([0.4, 0.4, 2.0])
    state, out, dt = np.zeros((3, 2)), np.zeros(3), 0.01
    for step in range(50):
        pid.pid_cascade(pos, vel, ref_pos, np.zeros(3), np.zeros(3), state, g, dt, True, out)
        # out uses the integral before this step's update: step * err * dt
        np.testing.assert_allclose(out, kp * err + ki * step * err * dt, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(state[:, pid.PID_STATE_INT], (step + 1) * err * dt, rtol=1e-12)
        np.testing.assert_allclose(state[:, pid.PID_STATE_PREV_ERR], err, rtol=1e-12)
    assert np.all(np.abs(ki * state[:, pid.PID_STATE_INT]) > 0.04)  # the integral's share is not negligible


# --- (c) the rover's kinematic controller (72) and dynamic compensation (74) ---------------------

def test_rover_compensation_is_the_papers_equation_with_a_large_coriolis_term():
    theta = np.array([0.3, 0.25, 0.8, 1.1, 0.4, 0.9])  # theta3 = 0.8: the Coriolis term matters
    params = np.zeros(9)
    params[ugv.UGV_THETA:ugv.UGV_THETA + 6] = theta
    params[ugv.UGV_POINT_OFFSET], params[ugv.UGV_SPEED_MAX], params[ugv.UGV_YAW_RATE_MAX] = 0.5, 100.0, 100.0
    gains = np.zeros(8)
    gains[ugv.UGV_K_X], gains[ugv.UGV_K_Y], gains[ugv.UGV_L_X], gains[ugv.UGV_L_Y] = 0.8, 0.7, 1.5, 1.2
    gains[ugv.UGV_K_U], gains[ugv.UGV_K_W], gains[ugv.UGV_L_U], gains[ugv.UGV_L_W] = 2.0, 1.6, 1.0, 1.3
    pos, heading, speed, yaw_rate = np.array([1.0, -2.0]), 0.4, 0.6, -0.9
    ref_pos, ref_vel, dt = np.array([1.8, -1.5]), np.array([0.5, 0.3]), 0.02
    prev_u, prev_w = 0.2, 0.1
    state = np.zeros(ugv.UGV_STATE_N)
    state[ugv.UGV_STATE_PREV_UD], state[ugv.UGV_STATE_PREV_WD], state[ugv.UGV_STATE_PRIMED] = prev_u, prev_w, 1.0

    # (72): v_d = K^-1 (x_d' + L tanh(L^-1 K e)), K^-1 the inverse of (70)'s [[c, -a s], [s, a c]].
    a = 0.5
    c, s = math.cos(heading), math.sin(heading)
    e = ref_pos - pos
    cmd = ref_vel + np.array([1.5, 1.2]) * np.tanh(np.array([0.8 / 1.5, 0.7 / 1.2]) * e)
    u_d, w_d = np.linalg.solve(np.array([[c, -a * s], [s, a * c]]), cmd)
    v_d = np.array([u_d, w_d])
    v = np.array([speed, yaw_rate])
    # (74): v_r = H (v_d' + T) + C(v) v_d + F(v) v_d
    t1, t2, t3, t4, t5, t6 = theta
    H = np.diag([t1, t2])
    C = np.array([[0.0, -t3 * yaw_rate], [t3 * yaw_rate, 0.0]])
    F = np.array([[t4, 0.0], [0.0, t6 + (t5 - t3) * speed]])
    T = np.array([1.0, 1.3]) * np.tanh(np.array([2.0 / 1.0, 1.6 / 1.3]) * (v_d - v))
    v_d_dot = (v_d - np.array([prev_u, prev_w])) / dt
    expected = H @ (v_d_dot + T) + C @ v_d + F @ v_d
    assert abs(C @ v_d).min() > 0.05  # the Coriolis part is a sizeable share of both inputs

    out = np.zeros(2)
    ugv.ugv_control(pos, heading, speed, yaw_rate, ref_pos, ref_vel, state, params, gains, dt, True, out)
    np.testing.assert_allclose(out, expected, rtol=1e-12)
    np.testing.assert_allclose([state[ugv.UGV_STATE_PREV_UD], state[ugv.UGV_STATE_PREV_WD]], v_d, rtol=1e-12)


def test_pid_velocity_corrections_are_clamped_to_the_velocity_limits():
    """A far setpoint asks for at most PID_XY_VEL_MAX horizontally (direction kept), PID_Z_VEL_MAX vertically."""
    g = pid_gains()
    ref_pos = np.array([30.0, 40.0, -10.0])  # P corrections 27, 36, -11 m/s: beyond 12 and 3 m/s
    state, out = np.zeros((3, 2)), np.zeros(3)
    pid.pid_cascade(np.zeros(3), np.zeros(3), ref_pos, np.zeros(3), np.zeros(3), state, g, 0.01, False, out)
    np.testing.assert_allclose(out, [1.8 * 12.0 * 0.6, 1.8 * 12.0 * 0.8, 4.0 * -3.0], rtol=1e-12)


def test_pid_derivative_term_is_the_rate_of_change_of_the_velocity_error():
    """With a D gain, out = kp e + ki I + kd (e_k - e_{k-1}) / dt: a growing error adds to the output."""
    g = pid_gains()
    g[pid.PID_XY_VEL_D], g[pid.PID_Z_VEL_D] = 0.15, 0.25
    kp, kd = np.array([1.8, 1.8, 4.0]), np.array([0.15, 0.15, 0.25])
    state, out, dt = np.zeros((3, 2)), np.zeros(3), 0.01
    prev_err = np.array([0.2, -0.1, 0.3])
    state[:, pid.PID_STATE_PREV_ERR] = prev_err
    vel = np.array([-0.3, 0.4, -0.2])  # at the reference position, moving: velocity error -vel
    err = -vel
    pid.pid_cascade(np.zeros(3), vel, np.zeros(3), np.zeros(3), np.zeros(3), state, g, dt, True, out)
    expected = kp * err + kd * (err - prev_err) / dt  # the integral is still 0 on this step
    assert np.all(np.abs(kd * (err - prev_err) / dt) > 1.0)  # the D share dominates: a sign slip would show
    np.testing.assert_allclose(out, expected, rtol=1e-12)
