"""One vehicle plant: the onboard step both simulators run at 1 kHz.

``quad_onboard_step`` is a quadrotor's attitude SMC -> '+' mixer -> RK4 physics with ground
contact; ``rover_onboard_step`` is the rover's (70)-(71).  The in-process kernel
(``sitl.kernel``) and the SITL's vehicle model (``sitl.vehicle_model``) both call these, so a
change to the airframe's realism (motor lag, drag, sensors) is written here once.

``freeze_on_ground``: while the quad rests on the ground (its state is on the contact plane, as
``quad_step`` leaves it) the attitude SMC's adaptive/integral states do not integrate, as PX4's
do not.  Both callers freeze (``sitl.vehicle_model.FREEZE_ON_GROUND``,
``sitl.kernel.FREEZE_ON_GROUND``); the bundled missions' quads start airborne or without ground,
so ``formation simulate`` figures are the same as before the kernel froze.

Profiles: a plant row of ``QUAD_N`` entries is the paper's model; a longer one with
``rigid_body.RP_PROFILE`` set is the realistic rigid body (``sitl.rigid_body``): the same
compiled step serves both, chosen per vehicle by its row.  The realistic row also carries its
onboard attitude law (``sitl.onboard``: the cascade designed for the rotor lag, or the SMC).
"""

from __future__ import annotations

from autopilot.control._jit import jit
from autopilot.control.attitude import attitude_smc
from autopilot.control.params import QUAD_ROTOR_MAX

from .onboard import realistic_onboard_step
from .physics import ACT_OMEGA_R, Q_EUL, Q_POS, Q_RATE, mix, quad_step, rover_step
from .rigid_body import is_realistic


@jit
def resting(x, ground_down):
    """True when a quadrotor's state is on the ground (``quad_step`` clamps a contact to the plane)."""
    return x[Q_POS + 2] >= ground_down


@jit
def quad_onboard_step(x, act, plant, nominal, dist, ground_down, sp_euler, sp_rate, thrust, attitude_on,
                      att_gains, att_state, dt, freeze_on_ground, sp_acc, moment, work):
    """Advance one quadrotor by ``dt``: attitude SMC, mixer, RK4; returns ground contact after the step.

    ``sp_euler``/``sp_rate``: attitude setpoint and its Euler-rate feed-forward; ``thrust``:
    normalised collective thrust (U1 = thrust * 4 * rotor max of the plant).  ``attitude_on``
    False (motors off or idle): no moments, the attitude loop does not run.  ``sp_acc`` (3,) is
    zeroed here and used as the attitude loop's acceleration feed-forward; ``moment`` (3,) and
    ``work`` (5, Q_N) are scratch.  ``nominal`` is the model the loop knows, ``plant`` the true one.
    A realistic plant row (``sitl.rigid_body``, ``[plant] profile = "realistic"``) selects the
    realistic rigid body; its state row is ``rigid_body.X_N`` long.  A paper row runs (1)-(6).
    """
    if is_realistic(plant):
        return realistic_onboard_step(x, act, plant, nominal, dist, ground_down, sp_euler, sp_rate, thrust,
                                      attitude_on, att_gains, att_state, dt, freeze_on_ground, sp_acc, moment)
    for i in range(3):
        sp_acc[i] = 0.0
        moment[i] = 0.0
    if attitude_on:
        adapt = not (freeze_on_ground and resting(x, ground_down))
        attitude_smc(x[Q_EUL:Q_EUL + 3], x[Q_RATE:Q_RATE + 3], act[ACT_OMEGA_R], sp_euler, sp_rate, sp_acc,
                     att_state, att_gains, nominal, dt, adapt, moment)
    mix(thrust * 4.0 * plant[QUAD_ROTOR_MAX], moment, plant, act)
    return quad_step(x, act, plant, dist, ground_down, dt, work)


@jit
def rover_onboard_step(x, speed_ref, yaw_rate_ref, params, dist, dt, work):
    """Advance one rover by ``dt`` with its reference inputs (u_r, omega_r); ``work`` is (5, R_N)."""
    rover_step(x, speed_ref, yaw_rate_ref, params, dist, dt, work)
