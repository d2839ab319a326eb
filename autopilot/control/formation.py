"""Leader-follower formation (10)-(18), (55)-(58) as a reference governor for each follower.

Reading (docs/control.md, "formation"): a follower's reference is (18) -- the leader's *measured*
position plus an offset rotated by the leader's *measured* heading -- where the offset is not the
desired one directly but a governed offset ``d_r`` that starts at the follower's actual offset and
is driven to the desired offset ``d^d`` by the formation SMC: (57)-(58) give the follower's body
velocities ``v = (V_X, V_Y, omega_F)`` and the relative kinematics (12)-(13) integrate ``d_r``.
The reference velocity is exactly the time derivative of the reference position, and at steady
state ``d_r = d^d`` so the reference is (18) itself; a step in the desired offset becomes a
finite-time, smooth reposition instead of a reference jump.

Offsets are in the leader frame: x forward, y right (the NED heading frame), z down.  With
``d = R(psi_L)^T (p_F - p_L)`` (10)-(11), the inverse is ``p_F = p_L + R(psi_L) d``; the paper's
printed (18) has the signs of a different convention and is not used literally.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit
from .smc import implicit_sqrt_term, sgn, wrap_angle

# Packed state of one follower's governor.
FORM_D_X = 0
FORM_D_Y = 1
FORM_PSI = 2
FORM_INT_CHI = 3  # 3 entries: integral of chi in (55)
FORM_V_SW = 6  # 3 entries: super-twisting integral of (58)
FORM_N = 9

# Reference output vector.
REF_POS = 0  # 3 entries
REF_VEL = 3
REF_ACC = 6
REF_YAW = 9
REF_YAW_RATE = 10
REF_YAW_ACC = 11
REF_N = 12


def rigid_slot(leader_pos, leader_vel, leader_acc, leader_yaw, leader_yaw_rate, leader_yaw_acc, offset):
    """NED position, velocity and acceleration of a slot rigidly at ``offset`` from its leader.

    The one home of the slot geometry outside the jitted governor: ``offset`` is (forward,
    right, down) in the leader frame; the leader's state is (..., 3) arrays and (...) yaw, yaw
    rate and yaw acceleration (one sample or a whole series).  With ``d = R(psi_L) offset``
    (the inverse of (10)-(11)) and ``J d = (-d_y, d_x)``::

        p = p_L + d,   p' = v_L + psi' J d,   p'' = a_L + psi'' J d - psi'^2 d

    which is (18) at the governor's steady state ``d_r = d^d`` (``formation_reference`` computes
    the same with the governed offset and its rate; tests/control/test_control_formation.py checks
    the two agree).  Returns (pos, vel, acc), each (..., 3).
    """
    forward, right, down = offset
    yaw = np.asarray(leader_yaw, dtype=float)
    w = np.asarray(leader_yaw_rate, dtype=float)
    w_dot = np.asarray(leader_yaw_acc, dtype=float)
    lp, lv, la = (np.asarray(x, dtype=float) for x in (leader_pos, leader_vel, leader_acc))
    c, s = np.cos(yaw), np.sin(yaw)
    # p_L + R d, summed left to right (as the simulator's start positions always were: bit for bit)
    pos = np.stack([lp[..., 0] + c * forward - s * right, lp[..., 1] + s * forward + c * right, lp[..., 2] + down],
                   axis=-1)
    rel_n, rel_e = c * forward - s * right, s * forward + c * right
    perp_n, perp_e = -rel_e, rel_n  # J R d: the offset turned by 90 deg (its derivative per unit yaw rate)
    vel = np.stack([lv[..., 0] + w * perp_n, lv[..., 1] + w * perp_e, lv[..., 2]], axis=-1)
    acc = np.stack([la[..., 0] + (w_dot * perp_n - w * w * rel_n), la[..., 1] + (w_dot * perp_e - w * w * rel_e),
                    la[..., 2]], axis=-1)
    return pos, vel, acc


@jit
def offset_in_leader_frame(leader_pos, leader_yaw, follower_pos, out):
    """(10)-(11): the follower's horizontal offset from the leader in the leader frame."""
    c = math.cos(leader_yaw)
    s = math.sin(leader_yaw)
    dx = follower_pos[0] - leader_pos[0]
    dy = follower_pos[1] - leader_pos[1]
    out[0] = c * dx + s * dy
    out[1] = -s * dx + c * dy


@jit
def formation_init(leader_pos, leader_yaw, follower_pos, follower_yaw, state):
    """Start the governor at the follower's actual offset and heading: no reference jump."""
    for i in range(FORM_N):
        state[i] = 0.0
    offset_in_leader_frame(leader_pos, leader_yaw, follower_pos, state)
    state[FORM_PSI] = follower_yaw


@jit
def formation_reference(leader_pos, leader_vel, leader_acc, leader_yaw, leader_yaw_rate, leader_yaw_acc,
                        offset, state, gains, dt, adapt, out):
    """Follower reference (position, velocity, acceleration, yaw) from the leader's measured state.

    ``offset``: desired (forward, right, down) offset in the leader frame; ``gains``: (3, 3) rows
    tau, eta1, eta2 per channel (longitudinal, lateral, heading); ``state``: FORM_N governor state,
    advanced by ``dt`` when ``adapt``.  Writes REF_N values to ``out``.
    """
    c_l = math.cos(leader_yaw)
    s_l = math.sin(leader_yaw)
    w_l = leader_yaw_rate
    v_xl = c_l * leader_vel[0] + s_l * leader_vel[1]  # leader body-frame velocities (7)-(8)
    v_yl = -s_l * leader_vel[0] + c_l * leader_vel[1]
    d_x = state[FORM_D_X]
    d_y = state[FORM_D_Y]
    psi_r = state[FORM_PSI]
    e_psi = wrap_angle(psi_r - leader_yaw)
    chi0 = offset[0] - d_x  # (15): e_X = d^d_X - d_X
    chi1 = offset[1] - d_y
    chi2 = e_psi
    # (16) with the heading row read as e_psi' = omega_F - omega_L.
    f0 = chi1 * w_l + v_xl - w_l * offset[1]
    f1 = -chi0 * w_l + v_yl + w_l * offset[0]
    f2 = -w_l
    chi = (chi0, chi1, chi2)
    f = (f0, f1, f2)
    rhs = [0.0, 0.0, 0.0]
    surface = [0.0, 0.0, 0.0]
    for k in range(3):
        tau = gains[0, k]
        s_k = chi[k] + tau * state[FORM_INT_CHI + k]  # (55), linear in chi
        surface[k] = s_k
        # (57) equivalent part plus (58) super twisting, both through G^-1 so that S' is the
        # super-twisting dynamics exactly; sig(S)^0.5 is discretised implicitly (no chattering).
        rhs[k] = -f[k] - tau * chi[k] - gains[1, k] * implicit_sqrt_term(s_k, dt * gains[1, k]) + state[FORM_V_SW + k]
    c_e = math.cos(e_psi)
    s_e = math.sin(e_psi)
    # G (17) = [[-c, s, 0], [-s, -c, 0], [0, 0, 1]] = blockdiag(-R(e_psi), 1); G^-1 = blockdiag(-R^T, 1).
    vx_f = -(c_e * rhs[0] + s_e * rhs[1])
    vy_f = -(-s_e * rhs[0] + c_e * rhs[1])
    w_f = rhs[2]
    # (12)-(13): the governed offset's rate.
    dd_x = d_y * w_l + vx_f * c_e - vy_f * s_e - v_xl
    dd_y = -d_x * w_l + vx_f * s_e + vy_f * c_e - v_yl
    # (18) with the inverse of (10)-(11), and its exact derivatives (offset acceleration omitted).
    rd_x = c_l * d_x - s_l * d_y
    rd_y = s_l * d_x + c_l * d_y
    out[REF_POS + 0] = leader_pos[0] + rd_x
    out[REF_POS + 1] = leader_pos[1] + rd_y
    out[REF_POS + 2] = leader_pos[2] + offset[2]
    # p' = v_L + R (w J d + d'),  J d = (-d_y, d_x)
    rel_vx = -w_l * d_y + dd_x
    rel_vy = w_l * d_x + dd_y
    out[REF_VEL + 0] = leader_vel[0] + c_l * rel_vx - s_l * rel_vy
    out[REF_VEL + 1] = leader_vel[1] + s_l * rel_vx + c_l * rel_vy
    out[REF_VEL + 2] = leader_vel[2]
    # p'' = a_L + R (w' J d - w^2 d + 2 w J d')
    rel_ax = -leader_yaw_acc * d_y - w_l * w_l * d_x - 2.0 * w_l * dd_y
    rel_ay = leader_yaw_acc * d_x - w_l * w_l * d_y + 2.0 * w_l * dd_x
    out[REF_ACC + 0] = leader_acc[0] + c_l * rel_ax - s_l * rel_ay
    out[REF_ACC + 1] = leader_acc[1] + s_l * rel_ax + c_l * rel_ay
    out[REF_ACC + 2] = leader_acc[2]
    out[REF_YAW] = psi_r
    out[REF_YAW_RATE] = w_f
    out[REF_YAW_ACC] = leader_yaw_acc
    if adapt:
        state[FORM_D_X] = d_x + dd_x * dt
        state[FORM_D_Y] = d_y + dd_y * dt
        state[FORM_PSI] = wrap_angle(psi_r + w_f * dt)
        for k in range(3):
            state[FORM_INT_CHI + k] += chi[k] * dt
            state[FORM_V_SW + k] -= gains[2, k] * sgn(surface[k]) * dt
