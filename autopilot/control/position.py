"""Position (40)-(45), altitude (31)-(35) and the attitude/thrust extraction (48)-(54).

Frames: NED world.  The loops produce a desired acceleration ``a`` (the virtual controls U_X,
U_Y, U_Z); ``thrust_attitude`` turns it into total thrust U1 and roll/pitch setpoints for the
FRD body with thrust along -z_body, i.e. ``a = g e3 - (U1/m) R e3`` (docs/control.md explains why
the paper's (1)-(2) signs are not used literally).
"""

from __future__ import annotations

import math

from ._jit import jit
from .params import QUAD_GRAVITY, QUAD_MASS, QUAD_ROTOR_MAX
from .smc import sts_axis

# Packed thrust limits (see ``ThrustLimits``).
LIM_TILT_MAX = 0
LIM_THRUST_MIN = 1  # normalised
LIM_THRUST_MAX = 2  # normalised
LIM_N = 3


@jit
def position_smc(pos, vel, ref_pos, ref_vel, ref_acc, state, gains, dt, adapt, out_acc):
    """Desired NED acceleration from the (terminal) super-twisting SMC of each axis: (42), (34)."""
    for i in range(3):
        u, _ = sts_axis(pos[i] - ref_pos[i], vel[i] - ref_vel[i], ref_acc[i], state[i], gains[i], dt, adapt)
        out_acc[i] = u


@jit
def thrust_attitude(acc, yaw, model, limits, out):
    """(48)-(54): total thrust and roll/pitch setpoints that realise the acceleration ``acc``.

    U1 is (34) evaluated at the commanded attitude, ``m |g e3 - a|``, so the asin arguments of (51)
    and (54) are at most 1 by construction; they are clamped anyway.  Before that the horizontal
    demand is limited so that the tilt stays within ``tilt_max`` and the total thrust within its
    limits, vertical first (as PX4 prioritises altitude).  Writes ``out = (roll, pitch,
    thrust_normalized)`` and returns U1 [N].
    """
    m = model[QUAD_MASS]
    g = model[QUAD_GRAVITY]
    thrust_full = 4.0 * model[QUAD_ROTOR_MAX]
    thrust_min = limits[LIM_THRUST_MIN] * thrust_full
    thrust_max = limits[LIM_THRUST_MAX] * thrust_full
    ax = acc[0]
    ay = acc[1]
    fz = g - acc[2]  # vertical specific force demanded from the rotors
    fz_min = thrust_min / m
    if fz < fz_min:
        fz = fz_min
    fz_max = thrust_max / m
    if fz > fz_max:
        fz = fz_max
    a_h = math.sqrt(ax * ax + ay * ay)
    a_h_max = fz * math.tan(limits[LIM_TILT_MAX])
    a_h_thrust = math.sqrt(max(fz_max * fz_max - fz * fz, 0.0))
    if a_h_thrust < a_h_max:
        a_h_max = a_h_thrust
    if a_h > a_h_max:
        scale = a_h_max / a_h
        ax *= scale
        ay *= scale
        a_h = a_h_max
    u1 = m * math.sqrt(a_h * a_h + fz * fz)
    if u1 < thrust_min:
        u1 = thrust_min
    s_psi = math.sin(yaw)
    c_psi = math.cos(yaw)
    k = m / u1
    s_phi = k * (-ax * s_psi + ay * c_psi)  # (50)-(51), NED form
    s_phi = min(max(s_phi, -1.0), 1.0)
    roll = math.asin(s_phi)
    c_phi = math.cos(roll)  # (53)
    s_theta = -k * (ax * c_psi + ay * s_psi) / c_phi  # (52), (54)
    s_theta = min(max(s_theta, -1.0), 1.0)
    out[0] = roll
    out[1] = math.asin(s_theta)
    out[2] = u1 / thrust_full
    return u1
