"""Sensor models of a realistic vehicle: IMU, barometer and a position sensor (mocap, RTK, GNSS).

``sensors_step`` advances one vehicle's sensors by one physics step from its true state and
writes what the sensors report now (``SS_OUT_*``).  It is the input an onboard estimator will
fuse (issue item 4); until then nothing feeds it to the loops (docs/realism.md).

* **IMU**, every step: gyro ``w + b_g + n``, accelerometer ``f + b_a + n`` (specific force in the
  body).  The white noise has std ``density / sqrt(dt)``.  The biases random-walk by
  ``walk * sqrt(WALK_EVERY dt)`` every ``WALK_EVERY`` steps.
* **Barometer**, at ``baro_rate_hz``: height ``-z + n``.
* **Heading** (magnetometer / heading source), at ``heading_rate_hz`` (``heading_step``): the true
  yaw plus white noise, wrapped to (-pi, pi].
* **Position**, at the preset's rate: truth plus white noise, plus for GNSS a first-order
  Gauss-Markov error of std ``corr_sigma`` and time constant ``corr_tau``.  Each fix is delivered
  ``latency`` after it was taken (a ring of ``RING`` fixes in flight).

Noise comes from ``sitl.turbulence``'s counter-based generator on the vehicle's own sensor seed,
so a run repeats bit for bit and every vehicle's sensors are independent.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control._jit import jit

from .config import SensorConfig
from .turbulence import normal_pair

# Position sensor presets: horizontal / vertical white std [m], correlated std horizontal /
# vertical [m] and its time constant [s], rate [Hz], latency [s] (docs/realism.md, "Sensors").
POSITION_PRESETS: dict[str, tuple[float, float, float, float, float, float, float]] = {
    "mocap": (0.001, 0.001, 0.0, 0.0, 1.0, 100.0, 0.005),
    "rtk": (0.015, 0.025, 0.0, 0.0, 1.0, 10.0, 0.05),
    "gnss": (0.3, 0.5, 0.7, 1.0, 60.0, 5.0, 0.1),
}

# Parameter row.
SP_GYRO_SIGMA = 0
SP_GYRO_WALK = 1
SP_ACC_SIGMA = 2
SP_ACC_WALK = 3
SP_BARO_SIGMA = 4
SP_BARO_EVERY = 5
SP_POS_SIGMA_H = 6
SP_POS_SIGMA_V = 7
SP_CORR_SIGMA_H = 8
SP_CORR_SIGMA_V = 9
SP_CORR_PHI = 10
SP_POS_EVERY = 11
SP_POS_LATENCY = 12  # steps
SP_SEED = 13
SP_HEADING_SIGMA = 14
SP_HEADING_EVERY = 15
SP_N = 16

# State row.
SS_GYRO_BIAS = 0  # 3
SS_ACC_BIAS = 3  # 3
SS_CORR = 6  # 3: GNSS correlated error
SS_OUT_GYRO = 9  # 3
SS_OUT_ACC = 12  # 3
SS_OUT_BARO = 15
SS_OUT_POS = 16  # 3: latest delivered fix
SS_OUT_POS_STEP = 19  # the step the delivered fix was taken at (-1: none yet)
SS_RING = 20  # RING x (step taken, x, y, z)
RING = 8
SS_NOISE = SS_RING + 4 * RING  # 2 scratch
SS_OUT_HEADING = SS_NOISE + 2  # latest heading sample [rad]
SS_N = SS_OUT_HEADING + 1

_PAIRS_PER_STEP = 16  # normal pairs a step may draw (counter = step * 16 + k)
WALK_EVERY = 10  # physics steps per bias random-walk step (a bias moves little in 10 ms; saves noise)


def sensor_seed(seed: int, index: int) -> int:
    """The sensor noise stream of quad ``index`` of a run seeded ``seed`` (independent of its turbulence)."""
    return int(np.random.SeedSequence([seed, index, 0x5E45]).generate_state(1, dtype=np.uint64)[0] >> np.uint64(12))


def sensor_params(cfg: SensorConfig, seed: int, dt: float) -> np.ndarray:
    """The (SP_N,) parameter row of ``cfg`` at physics step ``dt``, on sensor stream ``seed``."""
    sh, sv, ch, cv, tau, rate, latency = POSITION_PRESETS[cfg.position]
    latency = latency if cfg.position_latency_s is None else cfg.position_latency_s
    out = np.zeros(SP_N)
    out[SP_GYRO_SIGMA] = cfg.gyro_noise_density / math.sqrt(dt)
    out[SP_GYRO_WALK] = cfg.gyro_bias_walk * math.sqrt(WALK_EVERY * dt)
    out[SP_ACC_SIGMA] = cfg.accel_noise_density / math.sqrt(dt)
    out[SP_ACC_WALK] = cfg.accel_bias_walk * math.sqrt(WALK_EVERY * dt)
    out[SP_BARO_SIGMA] = cfg.baro_noise_m
    out[SP_BARO_EVERY] = max(1, round(1.0 / (cfg.baro_rate_hz * dt)))
    out[SP_POS_SIGMA_H], out[SP_POS_SIGMA_V] = sh, sv
    out[SP_CORR_SIGMA_H], out[SP_CORR_SIGMA_V] = ch, cv
    every = max(1, round(1.0 / (rate * dt)))
    out[SP_CORR_PHI] = math.exp(-every * dt / tau)
    out[SP_POS_EVERY] = every
    out[SP_POS_LATENCY] = round(latency / dt)
    out[SP_SEED] = float(seed % (1 << 52))
    out[SP_HEADING_SIGMA] = cfg.heading_noise_rad
    out[SP_HEADING_EVERY] = max(1, round(1.0 / (cfg.heading_rate_hz * dt)))
    return out


@jit
def sensors_init(params, state):
    """Zero biases, the GNSS error drawn from its stationary distribution, no fix yet."""
    for i in range(SS_N):
        state[i] = 0.0
    noise = state[SS_NOISE : SS_NOISE + 2]
    seed = params[SP_SEED]
    normal_pair(seed, 2.0**50, noise)
    state[SS_CORR] = params[SP_CORR_SIGMA_H] * noise[0]
    state[SS_CORR + 1] = params[SP_CORR_SIGMA_H] * noise[1]
    normal_pair(seed, 2.0**50 + 1.0, noise)
    state[SS_CORR + 2] = params[SP_CORR_SIGMA_V] * noise[0]
    state[SS_OUT_POS_STEP] = -1.0
    for k in range(RING):
        state[SS_RING + 4 * k] = -1.0


@jit
def _normals3(seed, counter, noise, out):
    normal_pair(seed, counter, noise)
    out[0] = noise[0]
    out[1] = noise[1]
    normal_pair(seed, counter + 1.0, noise)
    out[2] = noise[0]


@jit
def _imu_noise(params, state, seed, c, noise, sg, omega, bg, og, sa, force, ba, oa):
    """Gyro and accelerometer samples: truth + bias + white noise (three normal pairs, all six used)."""
    for k in range(3):
        normal_pair(seed, c + k, noise)
        i = 2 * k
        if i < 3:
            state[og + i] = omega[i] + state[bg + i] + params[sg] * noise[0]
        else:
            state[oa + i - 3] = force[i - 3] + state[ba + i - 3] + params[sa] * noise[0]
        i += 1
        if i < 3:
            state[og + i] = omega[i] + state[bg + i] + params[sg] * noise[1]
        else:
            state[oa + i - 3] = force[i - 3] + state[ba + i - 3] + params[sa] * noise[1]


@jit
def _walk(params, state, seed, c, noise):
    """One step of both bias random walks (three normal pairs)."""
    for k in range(3):
        normal_pair(seed, c + k, noise)
        state[SS_GYRO_BIAS + k] += params[SP_GYRO_WALK] * noise[0]
        state[SS_ACC_BIAS + k] += params[SP_ACC_WALK] * noise[1]


@jit
def sensors_step(params, state, step, pos, specific_force, omega, n3):
    """Advance the sensors to physics step ``step`` (an integer-valued float) from the truth.

    ``pos`` NED [m], ``specific_force`` and ``omega`` in the body (FRD) [m/s^2, rad/s]; ``n3`` is
    (3,) scratch.  Writes ``SS_OUT_*``.
    """
    seed = params[SP_SEED]
    noise = state[SS_NOISE : SS_NOISE + 2]
    c = step * _PAIRS_PER_STEP
    _imu_noise(params, state, seed, c, noise, SP_GYRO_SIGMA, omega, SS_GYRO_BIAS, SS_OUT_GYRO, SP_ACC_SIGMA,
               specific_force, SS_ACC_BIAS, SS_OUT_ACC)
    if step % WALK_EVERY == 0.0:  # the biases walk every WALK_EVERY steps (a step of walk * sqrt(WALK_EVERY dt))
        _walk(params, state, seed, c + 3.0, noise)
    if step % params[SP_BARO_EVERY] == 0.0:
        normal_pair(seed, c + 8.0, noise)
        state[SS_OUT_BARO] = -pos[2] + params[SP_BARO_SIGMA] * noise[0]
    if step % params[SP_POS_EVERY] == 0.0:
        _take_fix(params, state, step, pos, seed, c, noise, n3)
    _deliver(params, state, step)


@jit
def _take_fix(params, state, step, pos, seed, c, noise, n3):
    phi = params[SP_CORR_PHI]
    kick = math.sqrt(max(1.0 - phi * phi, 0.0))
    _normals3(seed, c + 10.0, noise, n3)
    state[SS_CORR] = phi * state[SS_CORR] + params[SP_CORR_SIGMA_H] * kick * n3[0]
    state[SS_CORR + 1] = phi * state[SS_CORR + 1] + params[SP_CORR_SIGMA_H] * kick * n3[1]
    state[SS_CORR + 2] = phi * state[SS_CORR + 2] + params[SP_CORR_SIGMA_V] * kick * n3[2]
    _normals3(seed, c + 12.0, noise, n3)
    slot = SS_RING + 4 * int((step // params[SP_POS_EVERY]) % RING)
    state[slot] = step
    state[slot + 1] = pos[0] + state[SS_CORR] + params[SP_POS_SIGMA_H] * n3[0]
    state[slot + 2] = pos[1] + state[SS_CORR + 1] + params[SP_POS_SIGMA_H] * n3[1]
    state[slot + 3] = pos[2] + state[SS_CORR + 2] + params[SP_POS_SIGMA_V] * n3[2]


@jit
def _deliver(params, state, step):
    """The newest fix whose latency has passed becomes the output."""
    latency = params[SP_POS_LATENCY]
    for k in range(RING):
        slot = SS_RING + 4 * k
        taken = state[slot]
        if taken >= 0.0 and taken + latency <= step and taken > state[SS_OUT_POS_STEP]:
            state[SS_OUT_POS_STEP] = taken
            for i in range(3):
                state[SS_OUT_POS + i] = state[slot + 1 + i]


@jit
def heading_step(params, state, step, yaw):
    """The heading source at physics step ``step``: a new sample of the true ``yaw`` every SP_HEADING_EVERY."""
    if step % params[SP_HEADING_EVERY] == 0.0:
        noise = state[SS_NOISE : SS_NOISE + 2]
        normal_pair(params[SP_SEED], step * _PAIRS_PER_STEP + 9.0, noise)
        h = yaw + params[SP_HEADING_SIGMA] * noise[0]
        state[SS_OUT_HEADING] = math.atan2(math.sin(h), math.cos(h))
