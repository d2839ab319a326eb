"""Dryden turbulence, one independent seeded stream per vehicle, stepped online at the plant rate.

The shaping filters are MIL-F-8785C's Dryden forms (MIL-HDBK-1797 gives the same), written as
frozen turbulence carried past the vehicle at the reference airspeed ``V``::

    H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + T_u s)                      T = L / V
    H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) T_v s) / (1 + T_v s)^2   (w likewise)

Each axis is a cascade of two first-order lags driven by unit white noise, discretised at ``dt``
(``x1' = phi x1 + n``, ``x2' = phi x2 + (1 - phi) x1``, ``phi = exp(-dt / T)``); the output is
``c1 x1 + c2 x2`` with ``c`` in the ratio of the numerator (u: (1, 0); v, w: (sqrt 3, 1 - sqrt 3)),
scaled so that the discrete filter's stationary standard deviation is exactly sigma.  The state
starts in the stationary distribution (``TURB_INIT`` holds the Cholesky factor of its covariance),
so the first second is as turbulent as the hundredth.

Low-altitude scales (MIL-HDBK-1797, h in ft): ``L_w = h``, ``sigma_w = sigma_u (0.177 +
0.000823 h)^0.4``; ``L_u = L_v`` and ``sigma_u = sigma_v`` are the mission's.

Noise is a counter-based generator (splitmix64 of the vehicle's seed and the step counter, Box-
Muller), so each vehicle's stream depends only on its own seed and step: independent of the
others, of the call order and of how a caller chunks its steps -- seeded runs repeat bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control._jit import jit

# Parameters of the three axes (north, east, down): phi, c1, c2, l11, l21, l22 per axis.
TURB_PHI = 0
TURB_C1 = 1
TURB_C2 = 2
TURB_L11 = 3
TURB_L21 = 4
TURB_L22 = 5
TURB_AXIS_N = 6
TURB_N = 3 * TURB_AXIS_N
# State: x1, x2 per axis.
TS_N = 6

FT = 0.3048  # m per ft
_MASK = (1 << 64) - 1
INIT_COUNTER = float(2**50)  # counters of the initial draw: beyond any run's steps


def low_altitude_scales(
    sigma_h: float, length_h: float, altitude_m: float
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(sigma_u, sigma_v, sigma_w), (L_u, L_v, L_w) in SI of the MIL-HDBK-1797 low-altitude form."""
    h_ft = altitude_m / FT
    ratio = (0.177 + 0.000823 * h_ft) ** 0.4  # sigma_w / sigma_u
    return (sigma_h, sigma_h, sigma_h * ratio), (length_h, length_h, altitude_m)


def _stationary(phi: float) -> np.ndarray:
    """Stationary covariance of x1' = phi x1 + n, x2' = phi x2 + (1 - phi) x1 (unit noise on x1)."""
    a = np.array([[phi, 0.0], [1.0 - phi, phi]])
    q = np.array([[1.0, 0.0], [0.0, 0.0]])
    lhs = np.eye(4) - np.kron(a, a)
    return np.linalg.solve(lhs, q.ravel()).reshape(2, 2)


def dryden_params(sigmas: tuple[float, ...], lengths: tuple[float, ...], airspeed: float, dt: float) -> np.ndarray:
    """The (TURB_N,) parameter row of three axes (u: first order, v and w: second order)."""
    out = np.zeros(TURB_N)
    for axis in range(3):
        phi = math.exp(-dt * airspeed / lengths[axis])
        p = _stationary(phi)
        c = np.array([1.0, 0.0]) if axis == 0 else np.array([math.sqrt(3.0), 1.0 - math.sqrt(3.0)])
        var = float(c @ p @ c)
        c = c * (sigmas[axis] / math.sqrt(var)) if var > 0.0 else c * 0.0
        chol = np.linalg.cholesky(p + 1e-300 * np.eye(2))
        base = axis * TURB_AXIS_N
        out[base + TURB_PHI] = phi
        out[base + TURB_C1], out[base + TURB_C2] = c
        out[base + TURB_L11], out[base + TURB_L21], out[base + TURB_L22] = chol[0, 0], chol[1, 0], chol[1, 1]
    return out


@jit
def _splitmix(z):
    z = (z + np.uint64(0x9E3779B97F4A7C15)) & np.uint64(_MASK)
    z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & np.uint64(_MASK)
    z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & np.uint64(_MASK)
    return z ^ (z >> np.uint64(31))


@jit
def uniform(seed, counter):
    """A uniform number in (0, 1) of the stream ``seed`` at ``counter`` (both integer-valued floats)."""
    z = _splitmix(_splitmix(np.uint64(int(seed))) ^ np.uint64(int(counter)))
    return ((z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@jit
def normal_pair(seed, counter, out):
    """Two independent standard normals of the stream ``seed`` at ``counter`` (Box-Muller)."""
    u1 = uniform(seed, 2.0 * counter)
    u2 = uniform(seed, 2.0 * counter + 1.0)
    r = math.sqrt(-2.0 * math.log(u1))
    out[0] = r * math.cos(2.0 * math.pi * u2)
    out[1] = r * math.sin(2.0 * math.pi * u2)


@jit
def dryden_init(params, seed, state, noise):
    """Draw ``state`` (TS_N,) from the filters' stationary distribution; ``noise`` is (4,) scratch."""
    for axis in range(3):
        normal_pair(seed, INIT_COUNTER + axis, noise[0:2])
        b = axis * TURB_AXIS_N
        state[2 * axis] = params[b + TURB_L11] * noise[0]
        state[2 * axis + 1] = params[b + TURB_L21] * noise[0] + params[b + TURB_L22] * noise[1]


@jit
def dryden_step(params, seed, counter, state, out, noise):
    """Advance the three filters one step (noise of step ``counter``); writes the gust velocity to ``out``."""
    normal_pair(seed, 2.0 * counter, noise[0:2])
    normal_pair(seed, 2.0 * counter + 1.0, noise[2:4])
    for axis in range(3):
        b = axis * TURB_AXIS_N
        phi = params[b + TURB_PHI]
        x1 = state[2 * axis]
        x2 = state[2 * axis + 1]
        state[2 * axis + 1] = phi * x2 + (1.0 - phi) * x1
        state[2 * axis] = phi * x1 + noise[axis]
        out[axis] = params[b + TURB_C1] * state[2 * axis] + params[b + TURB_C2] * state[2 * axis + 1]
