"""Plant models of the emulator: quadrotor 6-DOF (1)-(6) and the unicycle rover (70)-(71).

Quadrotor state (``Q_*``): NED position, NED velocity, ZYX Euler angles (roll, pitch, yaw of the
FRD body) and their rates -- the paper's model is written in Euler rates, and so is ours.  The
translational dynamics are the physically consistent NED form ``v' = g e3 - (U1/m) R e3 + a_d``
(the paper's (1)-(2) carry the signs of a z-up convention while its (3) is z-down); the rotational
ones are (4)-(6) with moments in N m.  Rotor thrusts come from a '+' mixer and are saturated to
[0, T_max] per rotor, so the moments a controller asks for are not always what the airframe gets.

Rover state (``R_*``): position of the controlled point (``a`` ahead of the axle), heading, forward
speed and yaw rate; inputs are the reference inputs (u_r, omega_r) of its internal loops (71).

All step functions are JIT-compiled and work on one vehicle's state in place; integration is
fixed-step RK4 at the caller's dt (1 ms): the rigid-body modes of this airframe are well below
the 1 kHz Nyquist rate and RK4 keeps the integration error far below the controller's own
discretisation effects at that step (tests/sitl/test_physics.py checks it against a finer step).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control._jit import jit
from autopilot.control.params import (
    QUAD_A1,
    QUAD_A2,
    QUAD_A3,
    QUAD_A4,
    QUAD_A5,
    QUAD_ARM,
    QUAD_B1,
    QUAD_B2,
    QUAD_B3,
    QUAD_GRAVITY,
    QUAD_KF,
    QUAD_MASS,
    QUAD_ROTOR_MAX,
    QUAD_YAW_MOMENT,
)
from autopilot.control.ugv import UGV_POINT_OFFSET, UGV_THETA

Q_POS = 0
Q_VEL = 3
Q_EUL = 6
Q_RATE = 9
Q_N = 12

R_X = 0
R_Y = 1
R_HEADING = 2
R_SPEED = 3
R_YAW_RATE = 4
R_N = 5

# Realised actuation of the last step (``mix``): U1, moments, Omega_r.
ACT_U1 = 0
ACT_MOMENT = 1  # 3 entries
ACT_OMEGA_R = 4
ACT_N = 5


@jit
def mix(u1, moment, plant, act):
    """'+' mixer with per-rotor saturation; writes realised U1, moments and Omega_r to ``act``.

    Rotors: 1 front, 2 right, 3 back, 4 left; roll = l (T4 - T2), pitch = l (T1 - T3),
    yaw = c (T1 + T3 - T2 - T4).  When a rotor would leave [0, T_max] the yaw moment is dropped
    first (as PX4's mixer gives yaw the lowest priority), then thrusts are clipped.
    """
    arm = plant[QUAD_ARM]
    c = plant[QUAD_YAW_MOMENT]
    t_max = plant[QUAD_ROTOR_MAX]
    base = 0.25 * u1
    roll = moment[0] / (2.0 * arm)
    pitch = moment[1] / (2.0 * arm)
    yaw = moment[2] / (4.0 * c)
    t1 = base + pitch
    t2 = base - roll
    t3 = base - pitch
    t4 = base + roll
    # Yaw enters rotors 1, 3 with + and 2, 4 with -: keep it within what the rotors have left.
    yaw_hi = min(min(t_max - t1, t_max - t3), min(t2, t4))
    yaw_lo = -min(min(t1, t3), min(t_max - t2, t_max - t4))
    if yaw_hi < yaw_lo:
        yaw = 0.0
    elif yaw > yaw_hi:
        yaw = yaw_hi
    elif yaw < yaw_lo:
        yaw = yaw_lo
    t1 = min(max(t1 + yaw, 0.0), t_max)
    t2 = min(max(t2 - yaw, 0.0), t_max)
    t3 = min(max(t3 + yaw, 0.0), t_max)
    t4 = min(max(t4 - yaw, 0.0), t_max)
    act[ACT_U1] = t1 + t2 + t3 + t4
    act[ACT_MOMENT + 0] = arm * (t4 - t2)
    act[ACT_MOMENT + 1] = arm * (t1 - t3)
    act[ACT_MOMENT + 2] = c * (t1 + t3 - t2 - t4)
    kf = plant[QUAD_KF]
    act[ACT_OMEGA_R] = math.sqrt(t1 / kf) - math.sqrt(t2 / kf) + math.sqrt(t3 / kf) - math.sqrt(t4 / kf)


@jit
def _quad_derivative(x, act, plant, dist, out):
    m = plant[QUAD_MASS]
    phi = x[Q_EUL]
    theta = x[Q_EUL + 1]
    psi = x[Q_EUL + 2]
    p = x[Q_RATE]
    q = x[Q_RATE + 1]
    r = x[Q_RATE + 2]
    s_phi = math.sin(phi)
    c_phi = math.cos(phi)
    s_th = math.sin(theta)
    c_th = math.cos(theta)
    s_psi = math.sin(psi)
    c_psi = math.cos(psi)
    k = act[ACT_U1] / m
    omega_r = act[ACT_OMEGA_R]
    for i in range(3):
        out[Q_POS + i] = x[Q_VEL + i]
        out[Q_EUL + i] = x[Q_RATE + i]
    out[Q_VEL + 0] = -(c_psi * s_th * c_phi + s_psi * s_phi) * k + dist[0]  # (1), NED
    out[Q_VEL + 1] = -(s_psi * s_th * c_phi - c_psi * s_phi) * k + dist[1]  # (2), NED
    out[Q_VEL + 2] = plant[QUAD_GRAVITY] - c_th * c_phi * k + dist[2]  # (3)
    out[Q_RATE + 0] = plant[QUAD_A1] * q * r - plant[QUAD_A2] * q * omega_r + plant[QUAD_B1] * act[ACT_MOMENT]  # (4)
    out[Q_RATE + 1] = (plant[QUAD_A3] * p * r - plant[QUAD_A4] * p * omega_r
                       + plant[QUAD_B2] * act[ACT_MOMENT + 1])  # (5)
    out[Q_RATE + 2] = plant[QUAD_A5] * p * q + plant[QUAD_B3] * act[ACT_MOMENT + 2]  # (6)


@jit
def quad_step(x, act, plant, dist, ground_down, dt, work):
    """Advance one quadrotor by ``dt`` with RK4 (inputs held), then apply ground contact.

    ``work`` is a (5, Q_N) scratch array (no allocation per step).  ``ground_down`` is the NED
    down coordinate of the ground under the vehicle (``inf`` disables contact).  Returns True when
    the vehicle is resting on the ground.
    """
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    _quad_derivative(x, act, plant, dist, k1)
    for i in range(Q_N):
        tmp[i] = x[i] + 0.5 * dt * k1[i]
    _quad_derivative(tmp, act, plant, dist, k2)
    for i in range(Q_N):
        tmp[i] = x[i] + 0.5 * dt * k2[i]
    _quad_derivative(tmp, act, plant, dist, k3)
    for i in range(Q_N):
        tmp[i] = x[i] + dt * k3[i]
    _quad_derivative(tmp, act, plant, dist, k4)
    for i in range(Q_N):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    x[Q_EUL + 2] = (x[Q_EUL + 2] + math.pi) % (2.0 * math.pi) - math.pi
    if x[Q_POS + 2] >= ground_down:
        # Resting on the skids: no penetration, no sliding, level, not rotating (yaw kept).
        x[Q_POS + 2] = ground_down
        if x[Q_VEL + 2] > 0.0:
            x[Q_VEL + 2] = 0.0
        x[Q_VEL + 0] = 0.0
        x[Q_VEL + 1] = 0.0
        x[Q_EUL + 0] = 0.0
        x[Q_EUL + 1] = 0.0
        for i in range(3):
            x[Q_RATE + i] = 0.0
        return True
    return False


@jit
def _rover_derivative(x, u_r, w_r, params, dist, out):
    a = params[UGV_POINT_OFFSET]
    t1 = params[UGV_THETA + 0]
    t2 = params[UGV_THETA + 1]
    t3 = params[UGV_THETA + 2]
    t4 = params[UGV_THETA + 3]
    t5 = params[UGV_THETA + 4]
    t6 = params[UGV_THETA + 5]
    h = x[R_HEADING]
    u = x[R_SPEED]
    w = x[R_YAW_RATE]
    out[R_X] = u * math.cos(h) - a * w * math.sin(h) + dist[0]  # (70)
    out[R_Y] = u * math.sin(h) + a * w * math.cos(h) + dist[1]
    out[R_HEADING] = w
    out[R_SPEED] = t3 / t1 * w * w - t4 / t1 * u + u_r / t1 + dist[2]  # (71)
    out[R_YAW_RATE] = -t5 / t2 * u * w - t6 / t2 * w + w_r / t2


@jit
def rover_step(x, u_r, w_r, params, dist, dt, work):
    """Advance one rover by ``dt`` with RK4; ``work`` is a (5, R_N) scratch array."""
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    _rover_derivative(x, u_r, w_r, params, dist, k1)
    for i in range(R_N):
        tmp[i] = x[i] + 0.5 * dt * k1[i]
    _rover_derivative(tmp, u_r, w_r, params, dist, k2)
    for i in range(R_N):
        tmp[i] = x[i] + 0.5 * dt * k2[i]
    _rover_derivative(tmp, u_r, w_r, params, dist, k3)
    for i in range(R_N):
        tmp[i] = x[i] + dt * k3[i]
    _rover_derivative(tmp, u_r, w_r, params, dist, k4)
    for i in range(R_N):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    x[R_HEADING] = (x[R_HEADING] + math.pi) % (2.0 * math.pi) - math.pi


# --- disturbances -------------------------------------------------------------------------------


def paper_disturbance(t: np.ndarray, onset_s: float = 40.0, ramp_s: float = 1.0, step: float = 2.0,
                      sine_amplitude: float = 0.5, sine_rate: float = 0.5) -> np.ndarray:
    """Deterministic stand-in for the paper's Figure 3 acceleration disturbance [m/s^2].

    Zero before ``onset_s``; a 1-cos ramp over ``ramp_s`` up to ``step``; plus
    ``sine_amplitude sin(sine_rate t)`` from the onset on.  Applied equally on north and east.
    """
    t = np.asarray(t, dtype=float)
    phase = np.clip((t - onset_s) / ramp_s, 0.0, 1.0)
    ramp = step * 0.5 * (1.0 - np.cos(np.pi * phase))
    return np.where(t >= onset_s, ramp + sine_amplitude * np.sin(sine_rate * t), 0.0)


def dryden_gust(n_steps: int, dt: float, rng: np.random.Generator, sigma: float = 1.0,
                length_scale: float = 50.0, airspeed: float = 5.0, drag_per_s: float = 0.3) -> np.ndarray:
    """Seeded Dryden-style gust as an acceleration disturbance, shape (n_steps, 3) [m/s^2].

    Each axis is the first-order Dryden shaping filter (a Gauss-Markov process of intensity
    ``sigma`` m/s and correlation length ``length_scale`` m at ``airspeed``), discretised exactly;
    the airframe feels it as linear drag ``drag_per_s * v_gust``.  Vertical intensity is halved,
    as Dryden's low-altitude model has it.
    """
    phi = math.exp(-airspeed * dt / length_scale)
    kick = math.sqrt(1.0 - phi * phi)
    noise = rng.standard_normal((n_steps, 3)) * (sigma * kick) * np.array([1.0, 1.0, 0.5])
    gust = np.empty((n_steps, 3))
    state = rng.standard_normal(3) * sigma * np.array([1.0, 1.0, 0.5])
    for k in range(n_steps):  # short Python loop only at set-up; scipy-free exact recursion
        state = phi * state + noise[k]
        gust[k] = state
    return drag_per_s * gust
