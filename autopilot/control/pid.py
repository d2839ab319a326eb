"""The baseline a PX4 user would fly: position P -> velocity PID -> acceleration (mc_pos_control).

Feeds the same ``thrust_attitude`` extraction as the SMC.  Velocity and acceleration feed-forward
come from the reference, as PX4 takes them from its trajectory setpoint.
"""

from __future__ import annotations

import math

from ._jit import jit
from .position import limit_acceleration

PID_XY_P = 0
PID_Z_P = 1
PID_XY_VEL_P = 2
PID_XY_VEL_I = 3
PID_XY_VEL_D = 4
PID_Z_VEL_P = 5
PID_Z_VEL_I = 6
PID_Z_VEL_D = 7
PID_XY_VEL_MAX = 8
PID_Z_VEL_MAX = 9
PID_INT_LIMIT = 10
PID_ANTI_WINDUP = 11  # 1: PX4's anti-windup of the velocity integrals while the command is limited
PID_N = 12

PID_STATE_INT = 0
PID_STATE_PREV_ERR = 1


@jit
def _velocity_correction(pos, ref_pos, gains):
    """Position P with the velocity limits: the velocity correction on top of the feed-forward."""
    vx = gains[PID_XY_P] * (ref_pos[0] - pos[0])
    vy = gains[PID_XY_P] * (ref_pos[1] - pos[1])
    vz = gains[PID_Z_P] * (ref_pos[2] - pos[2])
    v_h = math.sqrt(vx * vx + vy * vy)
    if v_h > gains[PID_XY_VEL_MAX]:
        vx *= gains[PID_XY_VEL_MAX] / v_h
        vy *= gains[PID_XY_VEL_MAX] / v_h
    vz = min(max(vz, -gains[PID_Z_VEL_MAX]), gains[PID_Z_VEL_MAX])
    return vx, vy, vz


@jit
def _pid_output(vel, ref_vel, ref_acc, state, gains, dt, correction, out_acc):
    for i in range(3):
        if i < 2:
            kp, ki, kd = gains[PID_XY_VEL_P], gains[PID_XY_VEL_I], gains[PID_XY_VEL_D]
        else:
            kp, ki, kd = gains[PID_Z_VEL_P], gains[PID_Z_VEL_I], gains[PID_Z_VEL_D]
        err = ref_vel[i] + correction[i] - vel[i]
        integ = state[i, PID_STATE_INT]
        deriv = (err - state[i, PID_STATE_PREV_ERR]) / dt if dt > 0.0 else 0.0
        out_acc[i] = ref_acc[i] + kp * err + ki * integ + kd * deriv


@jit
def _pid_integrate(vel, ref_vel, state, gains, dt, correction, excess):
    """Advance the velocity-error integrals; ``excess``: command minus what is realised, per axis."""
    limit = gains[PID_INT_LIMIT]
    for i in range(3):
        kp = gains[PID_XY_VEL_P] if i < 2 else gains[PID_Z_VEL_P]
        ki = gains[PID_XY_VEL_I] if i < 2 else gains[PID_Z_VEL_I]
        err = ref_vel[i] + correction[i] - vel[i]
        err_int = err
        x = excess[i]
        if x != 0.0:
            if i < 2:
                if kp > 0.0:
                    err_int = err - (2.0 / kp) * x  # tracking anti-windup (PX4: arw_gain = 2 / kp)
            elif (x > 0.0 and err > 0.0) or (x < 0.0 and err < 0.0):
                err_int = 0.0  # thrust at a limit and the error pushes further into it
        integ = state[i, PID_STATE_INT] + err_int * dt
        if ki > 0.0:
            integ = min(max(integ, -limit / ki), limit / ki)
        state[i, PID_STATE_INT] = integ
        state[i, PID_STATE_PREV_ERR] = err


@jit
def pid_cascade(pos, vel, ref_pos, ref_vel, ref_acc, state, gains, dt, adapt, out_acc):
    """Desired NED acceleration; ``state`` is (3, 2): velocity-error integral and previous error.

    No anti-windup here (the bundled SITL's own position loop has its own); the companion's
    controller is ``pid_cascade_limited``.
    """
    correction = _velocity_correction(pos, ref_pos, gains)
    _pid_output(vel, ref_vel, ref_acc, state, gains, dt, correction, out_acc)
    if adapt:
        _pid_integrate(vel, ref_vel, state, gains, dt, correction, (0.0, 0.0, 0.0))


@jit
def pid_cascade_limited(pos, vel, ref_pos, ref_vel, ref_acc, state, gains, model, limits, dt, adapt, out_acc):
    """``pid_cascade`` with PX4's anti-windup (mc_pos_control ``PositionControl::_velocityControl``)
    when ``PID_ANTI_WINDUP`` is on: horizontally a tracking (back-calculation) term, the integrated
    velocity error is ``err - (2 / kp) (a - a_limited)``; vertically the integral stops while the
    thrust is at a limit and the error pushes further into it.  ``a_limited`` is what (48)-(54)
    realise with the quad's ``model`` and ``limits`` (``position.limit_acceleration``).
    """
    correction = _velocity_correction(pos, ref_pos, gains)
    _pid_output(vel, ref_vel, ref_acc, state, gains, dt, correction, out_acc)
    if not adapt:
        return
    excess = (0.0, 0.0, 0.0)
    if gains[PID_ANTI_WINDUP] != 0.0:
        ax, ay, az = limit_acceleration(out_acc, model, limits)
        excess = (out_acc[0] - ax, out_acc[1] - ay, out_acc[2] - az)
    _pid_integrate(vel, ref_vel, state, gains, dt, correction, excess)
