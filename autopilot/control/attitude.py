"""Attitude SMC (19)-(27): the onboard inner loop that turns attitude setpoints into moments.

Runs inside each vehicle (the bundled SITL's 1 kHz loop); the companion never calls it.  Euler
angles are ZYX (roll phi, pitch theta, yaw psi) of the FRD body in the NED world; moments
U2..U4 are in N m about the body axes, so the plant reads ``phi'' = ... + b1 U2`` with b1 = 1/I_x
(the paper's (4)-(6) carry an extra arm length l that its controllers (22)-(26) do not; we use
moments throughout, docs/control.md).
"""

from __future__ import annotations

from ._jit import jit
from .params import QUAD_A1, QUAD_A2, QUAD_A3, QUAD_A4, QUAD_A5, QUAD_B1, QUAD_B2, QUAD_B3
from .smc import sts_axis, wrap_angle


@jit
def attitude_smc(euler, euler_rate, omega_r, sp_euler, sp_rate, sp_acc, state, gains, model, dt, adapt, out_moment):
    """Moments (U2, U3, U4) from (22)-(27) for one vehicle.

    ``euler``/``euler_rate``: measured (phi, theta, psi) and their rates; ``omega_r``: signed sum of
    rotor speeds (gyroscopic term); ``sp_*``: attitude setpoint and its feed-forward rate and
    acceleration; ``state``: (3, 2) super-twisting/adaptive states; ``gains``: (3, AXIS_N) packed;
    ``model``: nominal QUAD_* vector.  Writes ``out_moment`` (3,).
    """
    phi_dot = euler_rate[0]
    theta_dot = euler_rate[1]
    psi_dot = euler_rate[2]
    e_phi = euler[0] - sp_euler[0]
    e_theta = euler[1] - sp_euler[1]
    e_psi = wrap_angle(euler[2] - sp_euler[2])
    u_phi, _ = sts_axis(e_phi, phi_dot - sp_rate[0], sp_acc[0], state[0], gains[0], dt, adapt)
    u_theta, _ = sts_axis(e_theta, theta_dot - sp_rate[1], sp_acc[1], state[1], gains[1], dt, adapt)
    u_psi, _ = sts_axis(e_psi, psi_dot - sp_rate[2], sp_acc[2], state[2], gains[2], dt, adapt)
    # (22), (24), (26): invert the rotational dynamics (4)-(6) with the nominal coefficients.
    out_moment[0] = ((u_phi - model[QUAD_A1] * theta_dot * psi_dot + model[QUAD_A2] * theta_dot * omega_r)
                     / model[QUAD_B1])
    out_moment[1] = (u_theta - model[QUAD_A3] * phi_dot * psi_dot + model[QUAD_A4] * phi_dot * omega_r) / model[QUAD_B2]
    out_moment[2] = (u_psi - model[QUAD_A5] * phi_dot * theta_dot) / model[QUAD_B3]
