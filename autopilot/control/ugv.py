"""UGV follower: kinematic controller (72) and dynamic compensation (74) of ref. [52].

The controlled point is at ``a`` ahead of the wheel axle, so its kinematics are (70).  The
re-parametrisation factor the paper prints as ``i`` in (73)-(74) is 1 (Martins et al. 2008 use the
model as identified).  ``C`` and ``F`` are evaluated at the measured velocities and multiply the
desired ones, as (74) is written.
"""

from __future__ import annotations

import math

from ._jit import jit

UGV_THETA = 0  # 6 entries theta1..theta6
UGV_POINT_OFFSET = 6
UGV_SPEED_MAX = 7
UGV_YAW_RATE_MAX = 8
UGV_N = 9

UGV_K_X = 0
UGV_K_Y = 1
UGV_L_X = 2
UGV_L_Y = 3
UGV_K_U = 4
UGV_K_W = 5
UGV_L_U = 6
UGV_L_W = 7

UGV_STATE_PREV_UD = 0
UGV_STATE_PREV_WD = 1
UGV_STATE_PRIMED = 2
UGV_STATE_N = 3


@jit
def ugv_control(pos, heading, speed, yaw_rate, ref_pos, ref_vel, state, params, gains, dt, adapt, out):
    """Reference inputs (u_r, omega_r) for the robot's internal loops; written to ``out`` (2,)."""
    a = params[UGV_POINT_OFFSET]
    c = math.cos(heading)
    s = math.sin(heading)
    ex = ref_pos[0] - pos[0]
    ey = ref_pos[1] - pos[1]
    cmd_x = ref_vel[0] + gains[UGV_L_X] * math.tanh(gains[UGV_K_X] / gains[UGV_L_X] * ex)  # (72)
    cmd_y = ref_vel[1] + gains[UGV_L_Y] * math.tanh(gains[UGV_K_Y] / gains[UGV_L_Y] * ey)
    u_d = c * cmd_x + s * cmd_y
    w_d = (-s * cmd_x + c * cmd_y) / a
    if state[UGV_STATE_PRIMED] > 0.0 and dt > 0.0:
        du_d = (u_d - state[UGV_STATE_PREV_UD]) / dt
        dw_d = (w_d - state[UGV_STATE_PREV_WD]) / dt
    else:
        du_d = 0.0
        dw_d = 0.0
    t1 = params[UGV_THETA + 0]
    t2 = params[UGV_THETA + 1]
    t3 = params[UGV_THETA + 2]
    t4 = params[UGV_THETA + 3]
    t5 = params[UGV_THETA + 4]
    t6 = params[UGV_THETA + 5]
    tu = gains[UGV_L_U] * math.tanh(gains[UGV_K_U] / gains[UGV_L_U] * (u_d - speed))
    tw = gains[UGV_L_W] * math.tanh(gains[UGV_K_W] / gains[UGV_L_W] * (w_d - yaw_rate))
    # (74): v_r = H (v_d' + T) + C(v) v_d + F(v) v_d
    u_r = t1 * (du_d + tu) - t3 * yaw_rate * w_d + t4 * u_d
    w_r = t2 * (dw_d + tw) + t3 * yaw_rate * u_d + (t6 + (t5 - t3) * speed) * w_d
    out[0] = min(max(u_r, -params[UGV_SPEED_MAX]), params[UGV_SPEED_MAX])
    out[1] = min(max(w_r, -params[UGV_YAW_RATE_MAX]), params[UGV_YAW_RATE_MAX])
    if adapt:
        state[UGV_STATE_PREV_UD] = u_d
        state[UGV_STATE_PREV_WD] = w_d
        state[UGV_STATE_PRIMED] = 1.0
