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
from .smc import sts_axis_limited

# Packed thrust limits (see ``ThrustLimits``).
LIM_TILT_MAX = 0
LIM_THRUST_MIN = 1  # normalised
LIM_THRUST_MAX = 2  # normalised
LIM_N = 3


@jit
def position_smc(pos, vel, ref_pos, ref_vel, ref_acc, state, gains, model, limits, dt, adapt, out_acc):
    """Desired NED acceleration from the (terminal) super-twisting SMC of each axis: (42), (34).

    Saturation-aware: the law is first evaluated without integrating, the command is passed
    through the limits ``thrust_attitude`` will apply (``saturation``), and only then are the
    integrals advanced, each axis told whether (and in which direction) its command is cut
    (conditional integration, ``smc.sts_axis_limited``).  Unsaturated this is the plain law.
    """
    for i in range(3):
        u, _ = sts_axis_limited(pos[i] - ref_pos[i], vel[i] - ref_vel[i], ref_acc[i], state[i], gains[i], dt,
                                False, 0.0)
        out_acc[i] = u
    if not adapt:
        return
    sat_x, sat_y, sat_z = saturation(out_acc, model, limits)
    sats = (sat_x, sat_y, sat_z)
    for i in range(3):
        sts_axis_limited(pos[i] - ref_pos[i], vel[i] - ref_vel[i], ref_acc[i], state[i], gains[i], dt, True, sats[i])


@jit
def _limits_of(acc, model, limits):
    """``(fz, fz_raw, a_h, a_h_max)``: the vertical specific force the rotors are asked for, clamped
    to the thrust range (and before the clamp), the horizontal demand and the bound it is scaled
    to (tilt limit, and what the thrust left by the vertical demand allows): vertical first, as PX4."""
    m = model[QUAD_MASS]
    g = model[QUAD_GRAVITY]
    thrust_full = 4.0 * model[QUAD_ROTOR_MAX]
    thrust_min = limits[LIM_THRUST_MIN] * thrust_full
    thrust_max = limits[LIM_THRUST_MAX] * thrust_full
    ax = acc[0]
    ay = acc[1]
    fz_raw = g - acc[2]  # vertical specific force demanded from the rotors
    fz = fz_raw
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
    return fz, fz_raw, a_h, a_h_max


@jit
def saturation(acc, model, limits):
    """Which way ``thrust_attitude`` cuts each axis of ``acc``: +1 the realised acceleration is below
    the command on that axis, -1 above, 0 not limited (the anti-windup's ``saturated``)."""
    fz, fz_raw, a_h, a_h_max = _limits_of(acc, model, limits)
    sat_x = 0.0
    sat_y = 0.0
    if a_h > a_h_max:
        sat_x = 1.0 if acc[0] > 0.0 else (-1.0 if acc[0] < 0.0 else 0.0)
        sat_y = 1.0 if acc[1] > 0.0 else (-1.0 if acc[1] < 0.0 else 0.0)
    sat_z = 0.0
    if fz_raw > fz:  # more upward thrust asked than available: a_z (down) realised above the command
        sat_z = -1.0
    elif fz_raw < fz:
        sat_z = 1.0
    return sat_x, sat_y, sat_z


@jit
def limit_acceleration(acc, model, limits):
    """The acceleration ``thrust_attitude`` realises for the command ``acc``: ``(a_n, a_e, a_d)``."""
    fz, fz_raw, a_h, a_h_max = _limits_of(acc, model, limits)
    ax = acc[0]
    ay = acc[1]
    if a_h > a_h_max:
        scale = a_h_max / a_h
        ax *= scale
        ay *= scale
    az = acc[2] if fz == fz_raw else model[QUAD_GRAVITY] - fz  # exactly the command when not clamped
    return ax, ay, az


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
    thrust_full = 4.0 * model[QUAD_ROTOR_MAX]
    thrust_min = limits[LIM_THRUST_MIN] * thrust_full
    fz, _, a_h, a_h_max = _limits_of(acc, model, limits)
    ax = acc[0]
    ay = acc[1]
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
