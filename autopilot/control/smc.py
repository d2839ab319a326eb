"""The reusable sliding-surface + super-twisting piece shared by every SMC loop of the paper.

One *axis* tracks a scalar reference r(t) with a double-integrator-like plant ``q'' = u + d``:

    e = q - r,  e' = q' - r'
    S = k_e e + k_ed e' + k_t sig(e)^gamma                       (19), (31), (40)/(60)
    u = r'' - (k_e/k_ed) e' - (k_t/k_ed) dsig(e) e'               equivalent part (22), (34), (42)
          - (kd_sqrt/k_ed) sig(S)^0.5 + v                         super twisting (23), (42)
          - (kd_lin/k_ed) S                                       generalised STA (ours, 0 in the paper)
          + D_hat                                                 adaptive compensation (38)-(39)
    v' = -(kd_int/k_ed) sgn(S)                                    (28), (35), (43)
    D_hat' = proj(-zeta S / k_ed)     (69)   or   proj(-zeta q^T eta)   (45), projection (47)

Ablation switches (entries of the gains vector, so one compiled kernel runs every variant):
``AXIS_TERMINAL = 0`` drops ``k_t sig(e)^gamma`` (a linear surface with the same k_e),
``AXIS_TWISTING = 0`` drops ``sig(S)^0.5`` and ``v`` (v stays 0; law (45) still reads tau1, tau2 from
the gains), ``AXIS_ADAPT_LAW = ADAPT_OFF`` keeps D_hat at 0.

Saturation (docs/control.md, "Saturation and anti-windup"): ``sts_axis_limited`` takes the sign
of the cut (48)-(54) make to this axis's command; with ``AXIS_ANTI_WINDUP`` on, v and D_hat do not
integrate deeper into it (conditional integration).  ``AXIS_E_MAX > 0`` clamps the error that enters
the surface.  Both leave the unsaturated law bit for bit as it was.

``sig(x)^p = |x|^p sign(x)`` for every fractional power of a signed quantity.  The terminal term
``sig(e)^gamma`` is replaced inside a guard band ``|e| < guard`` by the odd cubic that matches it in
value and slope at ``|e| = guard`` (a C1 blend), so that its derivative ``dsig`` -- singular as
``gamma |e|^(gamma-1)`` at e = 0 -- is bounded by ``(3-gamma)/2 * guard^(gamma-1)``.  See
docs/control.md.

Gains of one axis are packed in a float64 vector (``AXIS_*`` indices) so that the same code runs
under numba and plain numpy; ``autopilot.control.params.AxisGains.pack`` builds it.  The state of
one axis is a float64 vector ``[v, D_hat]``.
"""

from __future__ import annotations

import math

from ._jit import jit

# Packed gain vector of one axis.
AXIS_K_E = 0  # weight of e in S
AXIS_K_ED = 1  # weight of e' in S (the control is normalised by it)
AXIS_K_TERM = 2  # weight of the terminal term sig(e)^gamma (0: linear surface, AST-SMC)
AXIS_GAMMA = 3  # terminal exponent, 0 < gamma < 1
AXIS_GUARD = 4  # half-width of the C1 guard band around e = 0
AXIS_KD_SQRT = 5  # super-twisting proportional gain on sig(S)^0.5
AXIS_KD_INT = 6  # super-twisting integral gain on sgn(S)
AXIS_ZETA = 7  # adaptation gain (0: no adaptive estimate)
AXIS_D_MIN = 8  # projection bounds of D_hat (47)
AXIS_D_MAX = 9
AXIS_ADAPT_LAW = 10  # 0: (69) D' = -zeta S, 1: (45) D' = -zeta q^T eta
AXIS_V_LIMIT = 11  # anti-windup bound on the super-twisting integral |v|
AXIS_IMPLICIT = 12  # 1: implicit (backward Euler) discretisation of the sig(S)^0.5 term
AXIS_KD_LIN = 13  # linear reaching term on S (generalised super twisting); 0 in the paper
AXIS_TERMINAL = 14  # ablation: 1 terminal term on, 0 off (linear surface with the same k_e)
AXIS_TWISTING = 15  # ablation: 1 super twisting on, 0 off (no sig(S)^0.5 term, no integral v)
AXIS_E_MAX = 16  # error clamp: |e| > e_max enters the surface as sign(e) e_max (0: no clamp)
AXIS_ANTI_WINDUP = 17  # 1: conditional integration of v and D_hat while the command is saturated
AXIS_N = 18

# State vector of one axis.
STATE_V = 0
STATE_D_HAT = 1
STATE_N = 2

ADAPT_SLIDING = 0.0  # (69)
ADAPT_LYAPUNOV = 1.0  # (45)
ADAPT_OFF = 2.0  # ablation: D_hat stays at 0 whatever zeta


@jit
def sig(x, power):
    """``|x|^power * sign(x)``; exactly 0 at 0, finite for every finite x."""
    if x > 0.0:
        return x**power
    if x < 0.0:
        return -((-x) ** power)
    return 0.0


@jit
def sgn(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@jit
def terminal(e, gamma, guard):
    """Guarded terminal term: returns ``(f(e), f'(e))`` with f = sig(e)^gamma outside the guard.

    Inside ``|e| < guard``: ``f = guard^gamma (a r + b r^3)``, r = e/guard, a = (3-gamma)/2,
    b = (gamma-1)/2, which matches value and slope at the band edge (C1), is odd, and has the
    bounded slope ``guard^(gamma-1) (a + 3 b r^2)``.
    """
    ae = abs(e)
    if ae >= guard:
        f = ae**gamma
        df = gamma * f / ae
        if e < 0.0:
            f = -f
        return f, df
    r = e / guard
    a = 0.5 * (3.0 - gamma)
    b = 0.5 * (gamma - 1.0)
    scale = guard**gamma
    return scale * r * (a + b * r * r), scale / guard * (a + 3.0 * b * r * r)


@jit
def implicit_sqrt_term(s, c):
    """``sig(S+)^0.5`` where ``S+ + c sig(S+)^0.5 = S``: the implicit (backward Euler) value.

    With ``c = dt * kd`` this is the super-twisting proportional term evaluated at the state it
    produces one step later; it equals ``sig(S)^0.5`` as dt -> 0, and near S = 0 it becomes linear
    (``S / c``) instead of switching, which removes the numerical chattering of the explicit form.
    """
    a = abs(s)
    y = 0.5 * (math.sqrt(c * c + 4.0 * a) - c)
    if s < 0.0:
        return -y
    return y


@jit
def project(d_hat, rate, d_min, d_max):
    """Discontinuous projection operator (47): stop adapting outward at a bound."""
    if d_hat >= d_max and rate > 0.0:
        return 0.0
    if d_hat <= d_min and rate < 0.0:
        return 0.0
    return rate


@jit
def sts_axis(e, e_dot, ref_acc, state, g, dt, adapt):
    """One step of the adaptive (terminal) super-twisting law of one axis, unsaturated command.

    Returns ``(u, S)``: the commanded second derivative (plant ``q'' = u + d``) and the sliding
    variable.  ``state = [v, D_hat]`` is advanced by ``dt`` (forward Euler) when ``adapt`` is true;
    ``adapt = False`` evaluates the law without integrating (e.g. while disarmed).
    """
    return sts_axis_limited(e, e_dot, ref_acc, state, g, dt, adapt, 0.0)


@jit
def hold_increment(rate, saturated):
    """Conditional integration: 0 when ``rate`` would drive the command further into saturation.

    ``saturated`` > 0: the command u is above what the vehicle realises (limited from above);
    < 0: below; 0: not saturated.  v and D_hat enter u with a + sign, so an increment of the
    same sign as ``saturated`` only winds up.
    """
    if saturated > 0.0 and rate > 0.0:
        return 0.0
    if saturated < 0.0 and rate < 0.0:
        return 0.0
    return rate


@jit
def sts_axis_limited(e, e_dot, ref_acc, state, g, dt, adapt, saturated):
    """``sts_axis`` that knows whether its command is saturated (``hold_increment``'s sign).

    With ``AXIS_ANTI_WINDUP`` on, the integrals v and D_hat do not integrate in the direction that
    deepens the saturation (conditional integration); with ``saturated = 0`` or the switch off this
    is exactly ``sts_axis``.  ``AXIS_E_MAX > 0`` bounds the error that enters the surface: beyond it
    the surface reads ``sign(e) e_max`` (and its derivative 0), so S = 0 is an approach at the
    bounded speed ``(k_e e_max + k_t sig(e_max)^gamma) / k_ed`` -- a saturation-aware reference.
    """
    k_e = g[AXIS_K_E]
    k_ed = g[AXIS_K_ED]
    e_max = g[AXIS_E_MAX]
    e_dot_e = e_dot  # the rate of the error terms of S (0 where the clamp holds them)
    if e_max > 0.0:
        if e > e_max:
            e = e_max
            e_dot_e = 0.0
        elif e < -e_max:
            e = -e_max
            e_dot_e = 0.0
    k_t = g[AXIS_K_TERM] if g[AXIS_TERMINAL] != 0.0 else 0.0
    if k_t != 0.0:
        f, df = terminal(e, g[AXIS_GAMMA], g[AXIS_GUARD])
    else:
        f = 0.0
        df = 0.0
    s = k_e * e + k_ed * e_dot + k_t * f
    v = state[STATE_V]
    d_hat = state[STATE_D_HAT]
    if g[AXIS_IMPLICIT] != 0.0 and dt > 0.0:
        s_half = implicit_sqrt_term(s, dt * g[AXIS_KD_SQRT])
    else:
        s_half = sig(s, 0.5)
    twisting = g[AXIS_TWISTING] != 0.0
    if twisting:
        u = (
            ref_acc
            - (k_e / k_ed) * e_dot_e
            - (k_t / k_ed) * df * e_dot_e
            - (g[AXIS_KD_SQRT] / k_ed) * s_half
            - (g[AXIS_KD_LIN] / k_ed) * s
            + v
            + d_hat
        )
    else:
        u = ref_acc - (k_e / k_ed) * e_dot_e - (k_t / k_ed) * df * e_dot_e - (g[AXIS_KD_LIN] / k_ed) * s + d_hat
    if adapt:
        hold = saturated if g[AXIS_ANTI_WINDUP] != 0.0 else 0.0
        if twisting:
            v_limit = g[AXIS_V_LIMIT]
            v = v + hold_increment(-(g[AXIS_KD_INT] / k_ed) * sgn(s), hold) * dt
            if v > v_limit:
                v = v_limit
            elif v < -v_limit:
                v = -v_limit
            state[STATE_V] = v
        zeta = g[AXIS_ZETA]
        if zeta != 0.0 and g[AXIS_ADAPT_LAW] != ADAPT_OFF:
            if g[AXIS_ADAPT_LAW] == ADAPT_LYAPUNOV:
                tau1 = g[AXIS_KD_SQRT] / k_ed
                tau2 = g[AXIS_KD_INT] / k_ed
                rate = -zeta * ((2.0 * tau2 + 0.5 * tau1 * tau1) * s_half - 0.5 * tau1 * v)  # (45)
            else:
                rate = -zeta * s / k_ed  # (69) on the normalised surface S / k_ed
            rate = project(d_hat, rate, g[AXIS_D_MIN], g[AXIS_D_MAX])
            rate = hold_increment(rate, hold)
            d_hat = d_hat + rate * dt
            d_hat = min(max(d_hat, g[AXIS_D_MIN]), g[AXIS_D_MAX])
            state[STATE_D_HAT] = d_hat
    return u, s


@jit
def wrap_angle(a):
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
