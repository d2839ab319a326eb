"""The baseline a PX4 user would fly: position P -> velocity PID -> acceleration (mc_pos_control).

Feeds the same ``thrust_attitude`` extraction as the SMC.  Velocity and acceleration feed-forward
come from the reference, as PX4 takes them from its trajectory setpoint.
"""

from __future__ import annotations

import math

from ._jit import jit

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

PID_STATE_INT = 0
PID_STATE_PREV_ERR = 1


@jit
def pid_cascade(pos, vel, ref_pos, ref_vel, ref_acc, state, gains, dt, adapt, out_acc):
    """Desired NED acceleration; ``state`` is (3, 2): velocity-error integral and previous error."""
    vx = gains[PID_XY_P] * (ref_pos[0] - pos[0])
    vy = gains[PID_XY_P] * (ref_pos[1] - pos[1])
    vz = gains[PID_Z_P] * (ref_pos[2] - pos[2])
    v_h = math.sqrt(vx * vx + vy * vy)
    if v_h > gains[PID_XY_VEL_MAX]:
        vx *= gains[PID_XY_VEL_MAX] / v_h
        vy *= gains[PID_XY_VEL_MAX] / v_h
    vz = min(max(vz, -gains[PID_Z_VEL_MAX]), gains[PID_Z_VEL_MAX])
    correction = (vx, vy, vz)
    limit = gains[PID_INT_LIMIT]
    for i in range(3):
        if i < 2:
            kp, ki, kd = gains[PID_XY_VEL_P], gains[PID_XY_VEL_I], gains[PID_XY_VEL_D]
        else:
            kp, ki, kd = gains[PID_Z_VEL_P], gains[PID_Z_VEL_I], gains[PID_Z_VEL_D]
        err = ref_vel[i] + correction[i] - vel[i]
        integ = state[i, PID_STATE_INT]
        deriv = (err - state[i, PID_STATE_PREV_ERR]) / dt if dt > 0.0 else 0.0
        out_acc[i] = ref_acc[i] + kp * err + ki * integ + kd * deriv
        if adapt:
            integ += err * dt
            if ki > 0.0:
                integ = min(max(integ, -limit / ki), limit / ki)
            state[i, PID_STATE_INT] = integ
            state[i, PID_STATE_PREV_ERR] = err
