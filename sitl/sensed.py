"""A realistic quadrotor that flies on its estimate: sensors -> estimator -> onboard loop -> plant.

``sensed_onboard_step`` wraps ``sitl.plant.quad_onboard_step`` for a vehicle with an estimator
(``sitl.estimator``, on the realistic profile).  Before the physics step it writes the estimate
into the state row's paper view (``Q_POS`` .. ``Q_RATE``: position, velocity, Euler angles and
the Euler rates of the bias-corrected gyro), which is what the onboard attitude SMC reads; the
rigid body (``sitl.rigid_body``) keeps the truth in its own entries and rewrites the view with the
truth after the step.  After the step the sensors sample the truth (specific force from the
step's velocity change, body rates, position, yaw) and the estimator advances by that sample, so
it holds the estimate of the time after the step.

The one piece of the onboard step that still reads the truth is the computed-torque term
``w x I w`` of ``rigid_body.euler_to_body_moment`` (the rigid body's rates): the gyro's noise
(2 mrad/s per sample) makes a difference of about 1e-8 N m there.
"""

from __future__ import annotations

from autopilot.control._jit import jit
from autopilot.control.params import QUAD_GRAVITY

from .estimator import E_INIT, E_VTRUE, estimate_view, estimator_init, estimator_step
from .physics import Q_EUL, Q_POS, Q_VEL
from .plant import quad_onboard_step
from .quaternion import quat_from_euler
from .rigid_body import RB_OMEGA, RB_QUAT, RB_VEL, X_INIT, X_RB
from .sensors import heading_step, sensors_init, sensors_step


@jit
def _sample_sensors(x, plant, sens_params, sens, step, dt, vel0, force, n3):
    """The sensors' sample of the truth after a physics step (``vel0``: the velocity before it; scratch (3,) x 2)."""
    s = x[X_RB:]
    w, qx, qy, qz = s[RB_QUAT], s[RB_QUAT + 1], s[RB_QUAT + 2], s[RB_QUAT + 3]
    a0 = (x[Q_VEL] - vel0[0]) / dt
    a1 = (x[Q_VEL + 1] - vel0[1]) / dt
    a2 = (x[Q_VEL + 2] - vel0[2]) / dt - plant[QUAD_GRAVITY]
    # specific force in the body: R^T (a - g e3)
    force[0] = (1.0 - 2.0 * (qy * qy + qz * qz)) * a0 + 2.0 * (qx * qy + w * qz) * a1 + 2.0 * (qx * qz - w * qy) * a2
    force[1] = 2.0 * (qx * qy - w * qz) * a0 + (1.0 - 2.0 * (qx * qx + qz * qz)) * a1 + 2.0 * (qy * qz + w * qx) * a2
    force[2] = 2.0 * (qx * qz + w * qy) * a0 + 2.0 * (qy * qz - w * qx) * a1 + (1.0 - 2.0 * (qx * qx + qy * qy)) * a2
    sensors_step(sens_params, sens, step, x[Q_POS:Q_POS + 3], force, s[RB_OMEGA:RB_OMEGA + 3], n3)
    heading_step(sens_params, sens, step, x[Q_EUL + 2])


@jit
def sensed_onboard_step(step, x, act, plant, nominal, dist, ground_down, sp_euler, sp_rate, thrust, attitude_on,
                        att_gains, att_state, dt, freeze_on_ground, sp_acc, moment, work, sens_params, sens,
                        est_params, est):
    """``quad_onboard_step`` on the estimate (module docstring); ``step`` counts this vehicle's physics steps."""
    if est[E_INIT] == 0.0:
        sensors_init(sens_params, sens)
        quat = work[4, 0:4]
        quat_from_euler(x[Q_EUL], x[Q_EUL + 1], x[Q_EUL + 2], quat)
        estimator_init(est_params, est, x[Q_POS:Q_POS + 3], x[Q_VEL:Q_VEL + 3], quat)
    vtrue = est[E_VTRUE:E_VTRUE + 3]
    initialised = x[X_INIT] != 0.0
    for i in range(3):  # the view may carry the estimate already (sitl.vehicle_model): the rigid body's own
        vtrue[i] = x[X_RB + RB_VEL + i] if initialised else x[Q_VEL + i]
    if initialised:  # the rigid body is set: its view may carry the estimate
        estimate_view(est, x)
    grounded = quad_onboard_step(x, act, plant, nominal, dist, ground_down, sp_euler, sp_rate, thrust, attitude_on,
                                 att_gains, att_state, dt, freeze_on_ground, sp_acc, moment, work)
    _sample_sensors(x, plant, sens_params, sens, float(step), dt, vtrue, work[3, 0:3], work[2, 0:3])
    estimator_step(est_params, est, sens_params, sens, float(step))
    return grounded
