"""The realistic quadrotor's onboard attitude loop: setpoint -> moment -> mixer -> rotors -> rigid body.

``realistic_onboard_step`` is ``sitl.plant.quad_onboard_step`` for a realistic plant row.  The row's
``RP_ONBOARD`` gains (``[plant.realistic.onboard]``) choose the law:

* ``"cascade"`` (default): attitude P -> body-rate PID -> computed torque
  (``autopilot.control.rate_loop``), designed for the rotor lag (docs/realism.md, "The onboard
  attitude loop"); its state lives in the vehicle's state row (``rigid_body.X_ONBOARD``);
* ``"smc"``: the attitude SMC of ``[gains.attitude]`` on Euler angles, turned into a body moment
  by ``euler_to_body_moment`` (the design of the paper's plant, which ignores the rotor lag).
"""

from __future__ import annotations

import math

from autopilot.control._jit import jit
from autopilot.control.attitude import attitude_smc
from autopilot.control.params import QUAD_B1, QUAD_B2, QUAD_B3, QUAD_N, QUAD_ROTOR_MAX
from autopilot.control.rate_loop import (
    LAW_CASCADE,
    ONB_LAW,
    OS_N,
    attitude_rate_setpoint,
    note_saturation,
    rate_pid_moment,
    reset_rate_state,
)

from .physics import ACT_MOMENT, ACT_OMEGA_R, Q_EUL, Q_POS, Q_RATE, mix
from .rigid_body import (
    RB_N,
    RB_OMEGA,
    RB_QUAT,
    RP_ONBOARD,
    X_INIT,
    X_ONBOARD,
    X_ONBOARD_SCRATCH,
    X_RB,
    _init_from_view,
    realistic_step,
)


@jit
def euler_to_body_moment(x, nominal, moment):
    """The onboard layer between the Euler-angle SMC and the mixer: its demand as a body moment.

    The attitude SMC is designed on (4)-(6), where Euler accelerations are ``b_i M_i``.  On a rigid
    body the Euler angles are not body axes, so the vehicle turns the demanded Euler accelerations
    into body accelerations (``w' = J(eta) eta'' + J'(eta, eta') eta'``) and the body moment
    ``I w' + w x I w`` with the nominal inertia (a computed-torque step, as geometric attitude
    controllers carry ``w x I w``).  Without it the kinematic coupling of pitch into heading at
    tilt overwhelms the small yaw authority of the rotors.
    """
    phi = x[Q_EUL]
    theta = x[Q_EUL + 1]
    d_phi, d_theta, d_psi = x[Q_RATE], x[Q_RATE + 1], x[Q_RATE + 2]
    sr, cr = math.sin(phi), math.cos(phi)
    sp, cp = math.sin(theta), math.cos(theta)
    a_phi = nominal[QUAD_B1] * moment[0]
    a_theta = nominal[QUAD_B2] * moment[1]
    a_psi = nominal[QUAD_B3] * moment[2]
    dp = a_phi - sp * a_psi - cp * d_theta * d_psi
    dq = cr * a_theta - sr * d_phi * d_theta + sr * cp * a_psi + cr * cp * d_phi * d_psi - sr * sp * d_theta * d_psi
    dr = -sr * a_theta - cr * d_phi * d_theta + cr * cp * a_psi - sr * cp * d_phi * d_psi - cr * sp * d_theta * d_psi
    s = x[X_RB : X_RB + RB_N]
    p, q, r = s[RB_OMEGA], s[RB_OMEGA + 1], s[RB_OMEGA + 2]
    ix, iy, iz = 1.0 / nominal[QUAD_B1], 1.0 / nominal[QUAD_B2], 1.0 / nominal[QUAD_B3]
    moment[0] = ix * dp + (iz - iy) * q * r
    moment[1] = iy * dq + (ix - iz) * r * p
    moment[2] = iz * dr + (iy - ix) * p * q


@jit
def realistic_onboard_step(
    x,
    act,
    plant,
    nominal,
    dist,
    ground_down,
    sp_euler,
    sp_rate,
    thrust,
    attitude_on,
    att_gains,
    att_state,
    dt,
    freeze_on_ground,
    sp_acc,
    moment,
):
    """``sitl.plant.quad_onboard_step`` for a realistic plant row: onboard attitude loop, mixer, rotors, rigid body."""
    if x[X_INIT] == 0.0:
        _init_from_view(x, plant, ground_down)
    for i in range(3):
        sp_acc[i] = 0.0
        moment[i] = 0.0
    if attitude_on:
        adapt = not (freeze_on_ground and x[Q_POS + 2] >= ground_down)
        gains = plant[QUAD_N + RP_ONBOARD :]
        if gains[ONB_LAW] == LAW_CASCADE:
            rb = x[X_RB : X_RB + RB_N]
            rate_sp = x[X_ONBOARD_SCRATCH : X_ONBOARD_SCRATCH + 3]
            inertia = x[X_ONBOARD_SCRATCH + 3 : X_ONBOARD_SCRATCH + 6]  # the nominal inertia
            inertia[0] = 1.0 / nominal[QUAD_B1]
            inertia[1] = 1.0 / nominal[QUAD_B2]
            inertia[2] = 1.0 / nominal[QUAD_B3]
            state = x[X_ONBOARD : X_ONBOARD + OS_N]
            attitude_rate_setpoint(rb[RB_QUAT : RB_QUAT + 4], sp_euler, sp_rate, gains, state, dt,
                                   adapt, rate_sp)
            rate_pid_moment(rb[RB_OMEGA : RB_OMEGA + 3], rate_sp, inertia, gains, state, dt, adapt, moment)
        else:
            attitude_smc(
                x[Q_EUL : Q_EUL + 3],
                x[Q_RATE : Q_RATE + 3],
                act[ACT_OMEGA_R],
                sp_euler,
                sp_rate,
                sp_acc,
                att_state,
                att_gains,
                nominal,
                dt,
                adapt,
                moment,
            )
            euler_to_body_moment(x, nominal, moment)
    else:
        reset_rate_state(x[X_ONBOARD : X_ONBOARD + OS_N])
    mix(thrust * 4.0 * plant[QUAD_ROTOR_MAX], moment, plant, act)
    if attitude_on:
        note_saturation(moment, act[ACT_MOMENT : ACT_MOMENT + 3], x[X_ONBOARD : X_ONBOARD + OS_N])
    return realistic_step(x, act, plant, dist, ground_down, dt)
