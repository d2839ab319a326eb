"""PX4's multicopter position controller (mc_pos_control's ``PositionControl``), as the SITL flies it.

The cascade PX4 v1.15 runs for position, velocity and acceleration setpoints:

1. position P (MPC_XY_P, MPC_Z_P) plus the velocity feed-forward gives the velocity setpoint; its
   horizontal part is limited to MPC_XY_VEL_MAX with the position correction prioritised over the
   feed-forward (``ControlMath::constrainXY``), its vertical part to MPC_Z_VEL_MAX_UP / _DN;
2. velocity PID (MPC_*_VEL_P_ACC, _I_ACC, _D_ACC; D on the measured acceleration) plus the
   acceleration feed-forward gives the acceleration setpoint;
3. the acceleration becomes a thrust vector: its direction tilted at most MPC_TILTMAX_AIR, its
   vertical part scaled by MPC_THR_HOVER, the thrust limited vertically first with a horizontal
   margin (MPC_THR_XY_MARG); the vertical integrator stops at the thrust limits, the horizontal one
   has PX4's tracking anti-windup (gain 2 / MPC_XY_VEL_P_ACC);
4. roll and pitch follow from the thrust direction and the yaw setpoint (``bodyzToAttitude``).

NaN components of a setpoint are not set (PX4's trajectory setpoint): an axis without position
follows its velocity; without velocity either it holds velocity 0; acceleration alone is pure
feed-forward (no velocity feedback on that axis).  Gains and limits are PX4's defaults (``PX4_GAINS``).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control._jit import jit

# Packed gains and limits (``pack_gains``).
G_XY_P = 0
G_Z_P = 1
G_XY_VEL_P = 2
G_XY_VEL_I = 3
G_XY_VEL_D = 4
G_Z_VEL_P = 5
G_Z_VEL_I = 6
G_Z_VEL_D = 7
G_Z_VEL_UP = 8
G_Z_VEL_DN = 9
G_THR_XY_MARG = 10
G_N = 11

# PX4 v1.15 defaults (mc_pos_control's multicopter_position_control_gain_params.c / _limits_params).
PX4_GAINS = {
    "MPC_XY_P": 0.95, "MPC_Z_P": 1.0,
    "MPC_XY_VEL_P_ACC": 1.8, "MPC_XY_VEL_I_ACC": 0.4, "MPC_XY_VEL_D_ACC": 0.2,
    "MPC_Z_VEL_P_ACC": 4.0, "MPC_Z_VEL_I_ACC": 2.0, "MPC_Z_VEL_D_ACC": 0.0,
    "MPC_Z_VEL_MAX_UP": 3.0, "MPC_Z_VEL_MAX_DN": 1.5, "MPC_THR_XY_MARG": 0.3,
}

# State (3, 3) per axis: velocity integral [m/s^2], previous velocity [m/s], filtered acceleration [m/s^2].
S_INT = 0
S_PREV_VEL = 1
S_ACC = 2
ACC_FILTER_TAU = 0.02  # s, first-order filter of the velocity derivative the D term uses
GRAVITY = 9.80665


def pack_gains(gains: dict[str, float] | None = None) -> np.ndarray:
    g = dict(PX4_GAINS, **(gains or {}))
    names = ("MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "MPC_XY_VEL_I_ACC", "MPC_XY_VEL_D_ACC", "MPC_Z_VEL_P_ACC",
             "MPC_Z_VEL_I_ACC", "MPC_Z_VEL_D_ACC", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MPC_THR_XY_MARG")
    return np.array([g[n] for n in names])


@jit
def constrain_xy(v0x, v0y, v1x, v1y, max_norm, out):
    """``ControlMath::constrainXY``: v0 + s v1 with the largest s in [0, 1] within ``max_norm`` (v0 first)."""
    sx = v0x + v1x
    sy = v0y + v1y
    if sx * sx + sy * sy <= max_norm * max_norm:
        out[0] = sx
        out[1] = sy
        return
    n0 = math.sqrt(v0x * v0x + v0y * v0y)
    if n0 >= max_norm:
        out[0] = v0x / n0 * max_norm
        out[1] = v0y / n0 * max_norm
        return
    n1 = math.sqrt(v1x * v1x + v1y * v1y)
    if n1 < 1e-9:
        out[0] = v0x
        out[1] = v0y
        return
    # |v0 + s v1| = max: s^2 |v1|^2 + 2 s v0.v1 + |v0|^2 - max^2 = 0, the positive root
    b = v0x * v1x + v0y * v1y
    c = n0 * n0 - max_norm * max_norm
    s = (-b + math.sqrt(b * b - n1 * n1 * c)) / (n1 * n1)
    out[0] = v0x + s * v1x
    out[1] = v0y + s * v1y


@jit
def _velocity_setpoint(pos, vel_sp, pos_sp, acc_sp, gains, xy_vel_max, v_sp, v_pos):
    """Step 1: position P plus the feed-forward, limited as PX4 limits it; NaN: no velocity control."""
    for i in range(3):
        kp = gains[G_XY_P] if i < 2 else gains[G_Z_P]
        corr = kp * (pos_sp[i] - pos[i])  # NaN without a position setpoint
        v = vel_sp[i]
        if math.isnan(v):
            v = corr
        elif not math.isnan(corr):
            v = v + corr
        v_sp[i] = v
        v_pos[i] = 0.0 if math.isnan(corr) else corr
    ffx = 0.0 if math.isnan(v_sp[0]) else v_sp[0] - v_pos[0]
    ffy = 0.0 if math.isnan(v_sp[1]) else v_sp[1] - v_pos[1]
    constrain_xy(v_pos[0], v_pos[1], ffx, ffy, xy_vel_max, v_pos)
    for i in range(2):
        if not math.isnan(v_sp[i]):
            v_sp[i] = v_pos[i]
    if not math.isnan(v_sp[2]):
        v_sp[2] = min(max(v_sp[2], -gains[G_Z_VEL_UP]), gains[G_Z_VEL_DN])
    for i in range(3):  # no setpoint at all: hold velocity 0; acceleration alone: no velocity feedback
        if math.isnan(v_sp[i]) and math.isnan(acc_sp[i]):
            v_sp[i] = 0.0


@jit
def _velocity_pid(vel, v_sp, acc_sp, state, gains, a_sp, verr):
    """Step 2: velocity PID (D on the measured acceleration) plus the acceleration feed-forward."""
    for i in range(3):
        kp = gains[G_XY_VEL_P] if i < 2 else gains[G_Z_VEL_P]
        kd = gains[G_XY_VEL_D] if i < 2 else gains[G_Z_VEL_D]
        ff = 0.0 if math.isnan(acc_sp[i]) else acc_sp[i]
        if math.isnan(v_sp[i]):
            verr[i] = 0.0
            a_sp[i] = ff
        else:
            verr[i] = v_sp[i] - vel[i]
            a_sp[i] = ff + kp * verr[i] + state[i, S_INT] - kd * state[i, S_ACC]


@jit
def _thrust(a_sp, tilt_max, hover, thr_min, thr_max, margin, out):
    """Step 3: PX4's _accelerationControl and thrust saturation; ``out`` = NED thrust vector (normalised)."""
    bx = -a_sp[0]
    by = -a_sp[1]
    bz = GRAVITY
    n = math.sqrt(bx * bx + by * by + bz * bz)
    bx /= n
    by /= n
    bz /= n
    if math.acos(min(max(bz, -1.0), 1.0)) > tilt_max:
        rn = math.sqrt(bx * bx + by * by)
        if rn < 1e-9:
            bx, by, rn = 1.0, 0.0, 1.0
        bx = math.sin(tilt_max) * bx / rn
        by = math.sin(tilt_max) * by / rn
        bz = math.cos(tilt_max)
    collective = min((a_sp[2] * (hover / GRAVITY) - hover) / bz, -thr_min)
    tx = bx * collective
    ty = by * collective
    tz = bz * collective
    t_xy = math.sqrt(tx * tx + ty * ty)
    allocated = min(t_xy, margin)  # vertical first, keeping a horizontal margin (v1.15)
    tz = max(tz, -math.sqrt(max(thr_max * thr_max - allocated * allocated, 0.0)))
    t_xy_max = math.sqrt(max(thr_max * thr_max - tz * tz, 0.0))
    if t_xy > t_xy_max:
        tx = tx / t_xy * t_xy_max
        ty = ty / t_xy * t_xy_max
    out[0] = tx
    out[1] = ty
    out[2] = tz


@jit
def _integrate(a_sp, thr, verr, state, gains, hover, thr_min, thr_max, dt):
    """PX4's anti-windup (vertical: stop at the thrust limits; horizontal: tracking) and the integration."""
    if (thr[2] >= -thr_min and verr[2] >= 0.0) or (thr[2] <= -thr_max and verr[2] <= 0.0):
        verr[2] = 0.0
    arw = 2.0 / gains[G_XY_VEL_P] if gains[G_XY_VEL_P] > 0.0 else 0.0
    px = thr[0] * (GRAVITY / hover)
    py = thr[1] * (GRAVITY / hover)
    if a_sp[0] * a_sp[0] + a_sp[1] * a_sp[1] > px * px + py * py:
        verr[0] -= arw * (a_sp[0] - px)
        verr[1] -= arw * (a_sp[1] - py)
    for i in range(3):
        ki = gains[G_XY_VEL_I] if i < 2 else gains[G_Z_VEL_I]
        state[i, S_INT] += verr[i] * ki * dt
    state[2, S_INT] = min(max(state[2, S_INT], -GRAVITY), GRAVITY)


@jit
def px4_position_control(pos, vel, pos_sp, vel_sp, acc_sp, yaw, state, gains, xy_vel_max, tilt_max, hover,
                         thr_min, thr_max, dt, adapt, work, out):
    """One run of the cascade; writes ``out = (roll, pitch, thrust_normalized)``.

    ``work`` is (4, 3) scratch; ``state`` (3, 3) as ``S_*``.  ``adapt`` False (resting on the
    ground) freezes the integrators.
    """
    v_sp = work[0]
    a_sp = work[1]
    verr = work[2]
    thr = work[3]
    alpha = dt / (ACC_FILTER_TAU + dt)
    for i in range(3):
        state[i, S_ACC] += alpha * ((vel[i] - state[i, S_PREV_VEL]) / dt - state[i, S_ACC])
        state[i, S_PREV_VEL] = vel[i]
    _velocity_setpoint(pos, vel_sp, pos_sp, acc_sp, gains, xy_vel_max, v_sp, thr)  # thr: scratch here
    _velocity_pid(vel, v_sp, acc_sp, state, gains, a_sp, verr)
    _thrust(a_sp, tilt_max, hover, thr_min, thr_max, gains[G_THR_XY_MARG], thr)
    if adapt:
        _integrate(a_sp, thr, verr, state, gains, hover, thr_min, thr_max, dt)
    # Step 4: attitude from the thrust direction and the yaw (ZYX Euler; PX4's bodyzToAttitude)
    thrust = math.sqrt(thr[0] * thr[0] + thr[1] * thr[1] + thr[2] * thr[2])
    zx = -thr[0] / thrust
    zy = -thr[1] / thrust
    c = math.cos(yaw)
    s = math.sin(yaw)
    hx = c * zx + s * zy  # body z in the heading frame: (cos(roll) sin(pitch), -sin(roll), cos(roll) cos(pitch))
    hy = -s * zx + c * zy
    out[0] = math.asin(min(max(-hy, -1.0), 1.0))
    out[1] = math.atan2(hx, -thr[2] / thrust)
    out[2] = thrust
