"""The realistic quadrotor: Newton-Euler with a quaternion, rotor lag, drag on the air, Dryden, ground effect.

Selected per vehicle by the plant row: a paper plant row is ``QUAD_N`` long; a realistic one
carries ``RP_N`` more entries (``RP_*``, built by ``realistic_vector``) with ``RP_PROFILE`` = 1.
``sitl.plant.quad_onboard_step`` dispatches on it, so the kernel and the SITL compile one step.

State: a realistic vehicle's state row is ``X_N`` long.  Its first ``Q_N`` entries are the
paper's state (NED position and velocity, ZYX Euler angles and Euler rates), written after every
step from the rigid body, so whatever reads a state row (measurements, logs, telemetry, ground
contact) works unchanged.  Then: an init flag (0: the rigid body is set from the Euler view on
the first step, so callers place a vehicle as they place a paper one), the rigid body ``X_RB``
(position, velocity, quaternion w x y z body FRD -> NED, body rates), the four rotor thrusts, the
Dryden state, the current wind and a step counter, RK4 scratch, and the onboard attitude
loop's state (``X_ONBOARD``, ``sitl.onboard``).  The plant row's ``RP_ONBOARD`` entries are that
loop's gains (``[plant.realistic.onboard]``).

Model (docs/realism.md): ``m v' = m g e3 + R (0, 0, -sum T_i) - m R D R^T v_air
- 1/2 rho CdA |v_air| v_air + m a_d`` with ``v_air = v - wind`` and ``D = diag(k_xy, k_xy, k_z)``
(rotor drag, linear in the body's air velocity); ``I w' = M - w x I w - w x (J_r Omega_r e3)``;
``q' = 1/2 q (0, w)``, renormalised after each step.  Rotor thrusts follow the mixer's saturated
commands with a first-order lag (exact discretisation), and near the ground each rotor's thrust
is multiplied by Cheeseman-Bennett's ``1 / (1 - (R / 4 z)^2)`` (z >= R / 2).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from autopilot.control._jit import jit
from autopilot.control.params import (
    QUAD_ARM,
    QUAD_B1,
    QUAD_B2,
    QUAD_B3,
    QUAD_GRAVITY,
    QUAD_KF,
    QUAD_MASS,
    QUAD_N,
    QUAD_ROTOR_MAX,
    QUAD_YAW_MOMENT,
    QuadParams,
)
from autopilot.control.rate_loop import ONB_N, OS_N

from .config import GustConfig, RealisticConfig
from .physics import ACT_MOMENT, ACT_OMEGA_R, ACT_U1, Q_EUL, Q_N, Q_POS, Q_RATE, Q_VEL
from .quaternion import quat_from_euler
from .turbulence import TS_N, TURB_N, dryden_init, dryden_params, dryden_step, low_altitude_scales

PROFILE_PAPER = 0.0
PROFILE_REALISTIC = 1.0

# Realistic plant row, after the QUAD_N paper entries.
RP_PROFILE = 0
RP_TAU = 1  # rotor time constant, s
RP_INERTIA = 2  # 3: I_x, I_y, I_z
RP_JR = 5  # rotor inertia
RP_DRAG_XY = 6  # 1/s
RP_DRAG_Z = 7  # 1/s
RP_CDA = 8  # m^2
RP_RHO = 9  # kg/m^3
RP_ROTOR_RADIUS = 10
RP_GROUND_EFFECT = 11  # 0 / 1
RP_WIND = 12  # 3: mean wind NED
RP_SEED = 15  # the vehicle's turbulence stream
RP_TURB_ON = 16
RP_TURB = 17  # TURB_N entries (sitl.turbulence)
RP_ONBOARD = RP_TURB + TURB_N  # ONB_N: the onboard attitude loop's gains (autopilot.control.rate_loop)
RP_N = RP_ONBOARD + ONB_N

# Realistic state row, after the Q_N paper entries.
X_INIT = Q_N
X_RB = Q_N + 1  # RB_N entries
RB_POS = 0
RB_VEL = 3
RB_QUAT = 6
RB_OMEGA = 10
RB_N = 13
X_ROTOR = X_RB + RB_N  # 4 rotor thrusts, N
X_TURB = X_ROTOR + 4  # TS_N
X_WIND = X_TURB + TS_N  # 3: wind at the vehicle now (mean + turbulence), NED
X_COUNT = X_WIND + 3  # physics steps since the start (the turbulence counter)
X_WORK = X_COUNT + 1  # 5 x RB_N scratch, then 4 + 4 + 3 more
X_GUST = X_WORK + 5 * RB_N + 8  # 3: the turbulence of the last update, held
X_ONBOARD = X_WORK + 5 * RB_N + 11  # OS_N: the onboard rate loop's state (autopilot.control.rate_loop)
X_ONBOARD_SCRATCH = X_ONBOARD + OS_N  # 6: its rate setpoint and the nominal inertia
X_N = X_ONBOARD_SCRATCH + 6
# Physics steps per turbulence update (held between): Dryden's bandwidth V / L is ~0.1 rad/s, so
# 100 Hz resolves it with room to spare and saves most of the noise generation.
TURB_EVERY = 10


def realistic_vector(
    plant: np.ndarray, airframe: QuadParams, cfg: RealisticConfig, gust: GustConfig | None, seed: int, dt: float
) -> np.ndarray:
    """A paper plant row (uncertainty applied) extended to the realistic profile.

    The true inertia is the row's (``1 / b_i``: the paper's b-scale uncertainty applies); the
    Euler couplings come from Newton-Euler itself, so the a-scale has no counterpart.  ``gust``
    sets the Dryden turbulence (None: none); ``seed`` the vehicle's own stream.
    """
    out = np.zeros(QUAD_N + RP_N)
    out[:QUAD_N] = plant[:QUAD_N]
    r = out[QUAD_N:]
    r[RP_PROFILE] = PROFILE_REALISTIC
    r[RP_TAU] = cfg.rotor_time_constant_s
    r[RP_INERTIA : RP_INERTIA + 3] = 1.0 / plant[QUAD_B1], 1.0 / plant[QUAD_B2], 1.0 / plant[QUAD_B3]
    r[RP_JR] = airframe.rotor_inertia
    r[RP_DRAG_XY] = cfg.rotor_drag_per_s
    r[RP_DRAG_Z] = cfg.vertical_drag_per_s
    r[RP_CDA] = cfg.body_drag_area_m2
    r[RP_RHO] = cfg.air_density_kgpm3
    r[RP_ROTOR_RADIUS] = cfg.rotor_radius_m
    r[RP_GROUND_EFFECT] = 1.0 if cfg.ground_effect else 0.0
    r[RP_WIND : RP_WIND + 3] = cfg.wind_ned_mps
    r[RP_SEED] = float(seed % (1 << 52))
    if gust is not None and gust.sigma_mps > 0.0:
        sigmas, lengths = low_altitude_scales(gust.sigma_mps, gust.length_scale_m, cfg.turbulence_altitude_m)
        r[RP_TURB_ON] = 1.0
        r[RP_TURB : RP_TURB + TURB_N] = dryden_params(sigmas, lengths, gust.airspeed_mps, TURB_EVERY * dt)
    r[RP_ONBOARD : RP_ONBOARD + ONB_N] = cfg.onboard.pack()
    return out


def plant_rows(
    plant: np.ndarray,
    airframe: QuadParams,
    profile: str,
    cfg: RealisticConfig,
    gust: GustConfig | None,
    seed: int,
    n_quads: int,
    dt: float,
) -> np.ndarray:
    """(n_quads, ...) plant rows of a profile: the paper row tiled, or realistic rows with each quad's own stream."""
    if profile == "paper":
        return np.tile(plant, (n_quads, 1))
    return np.array(
        [realistic_vector(plant, airframe, cfg, gust, vehicle_seed(seed, q), dt) for q in range(n_quads)]
    ).reshape(n_quads, QUAD_N + RP_N)


def state_n(profile: str) -> int:
    """Entries of a quad's state row under ``profile``."""
    return Q_N if profile == "paper" else X_N


def row_builder(
    airframe: QuadParams, cfg: RealisticConfig, gust: GustConfig | None, seed: int, dt: float
) -> Callable[[np.ndarray], np.ndarray]:
    """For the SITL's ``QuadModel``: a paper row (mass and uncertainty applied) -> this vehicle's realistic row."""
    return lambda plant: realistic_vector(plant, airframe, cfg, gust, seed, dt)


def vehicle_seed(seed: int, index: int) -> int:
    """The turbulence stream of vehicle ``index`` of a run seeded ``seed``."""
    return int(np.random.SeedSequence([seed, index, 0x7475]).generate_state(1, dtype=np.uint64)[0] >> np.uint64(12))


@jit
def is_realistic(plant):
    return plant.shape[0] > QUAD_N and plant[QUAD_N + RP_PROFILE] == PROFILE_REALISTIC


@jit
def rb_derivative(s, u1, moment, omega_r, plant, wind, dist, out):
    """Time derivative of the rigid body ``s`` (RB_N) under total thrust ``u1`` and ``moment`` (body)."""
    r = QUAD_N
    m = plant[QUAD_MASS]
    q = s[RB_QUAT : RB_QUAT + 4]
    w0, x0, y0, z0 = q[0], q[1], q[2], q[3]
    # body -> NED rotation, inline (no allocation)
    r00 = 1.0 - 2.0 * (y0 * y0 + z0 * z0)
    r01 = 2.0 * (x0 * y0 - w0 * z0)
    r02 = 2.0 * (x0 * z0 + w0 * y0)
    r10 = 2.0 * (x0 * y0 + w0 * z0)
    r11 = 1.0 - 2.0 * (x0 * x0 + z0 * z0)
    r12 = 2.0 * (y0 * z0 - w0 * x0)
    r20 = 2.0 * (x0 * z0 - w0 * y0)
    r21 = 2.0 * (y0 * z0 + w0 * x0)
    r22 = 1.0 - 2.0 * (x0 * x0 + y0 * y0)
    ax = s[RB_VEL] - wind[0]
    ay = s[RB_VEL + 1] - wind[1]
    az = s[RB_VEL + 2] - wind[2]
    # air velocity in the body, rotor drag there, back to NED
    bx = (r00 * ax + r10 * ay + r20 * az) * plant[r + RP_DRAG_XY]
    by = (r01 * ax + r11 * ay + r21 * az) * plant[r + RP_DRAG_XY]
    bz = (r02 * ax + r12 * ay + r22 * az) * plant[r + RP_DRAG_Z]
    quad = 0.5 * plant[r + RP_RHO] * plant[r + RP_CDA] * math.sqrt(ax * ax + ay * ay + az * az) / m
    k = u1 / m
    for i in range(3):
        out[RB_POS + i] = s[RB_VEL + i]
    out[RB_VEL + 0] = -r02 * k - (r00 * bx + r01 * by + r02 * bz) - quad * ax + dist[0]
    out[RB_VEL + 1] = -r12 * k - (r10 * bx + r11 * by + r12 * bz) - quad * ay + dist[1]
    out[RB_VEL + 2] = plant[QUAD_GRAVITY] - r22 * k - (r20 * bx + r21 * by + r22 * bz) - quad * az + dist[2]
    p = s[RB_OMEGA]
    qq = s[RB_OMEGA + 1]
    rr = s[RB_OMEGA + 2]
    out[RB_QUAT + 0] = 0.5 * (-x0 * p - y0 * qq - z0 * rr)
    out[RB_QUAT + 1] = 0.5 * (w0 * p + y0 * rr - z0 * qq)
    out[RB_QUAT + 2] = 0.5 * (w0 * qq - x0 * rr + z0 * p)
    out[RB_QUAT + 3] = 0.5 * (w0 * rr + x0 * qq - y0 * p)
    ix = plant[r + RP_INERTIA]
    iy = plant[r + RP_INERTIA + 1]
    iz = plant[r + RP_INERTIA + 2]
    h = plant[r + RP_JR] * omega_r  # rotor angular momentum along body z
    # I w' = M - w x I w - w x (0, 0, h)
    out[RB_OMEGA + 0] = (moment[0] - (qq * iz * rr - rr * iy * qq) - qq * h) / ix
    out[RB_OMEGA + 1] = (moment[1] - (rr * ix * p - p * iz * rr) + p * h) / iy
    out[RB_OMEGA + 2] = (moment[2] - (p * iy * qq - qq * ix * p)) / iz


@jit
def rb_rk4(s, u1, moment, omega_r, plant, wind, dist, dt, work):
    """One RK4 step of the rigid body, inputs held; renormalises the quaternion.  ``work`` (5, RB_N)."""
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    tmp = work[4]
    rb_derivative(s, u1, moment, omega_r, plant, wind, dist, k1)
    for i in range(RB_N):
        tmp[i] = s[i] + 0.5 * dt * k1[i]
    rb_derivative(tmp, u1, moment, omega_r, plant, wind, dist, k2)
    for i in range(RB_N):
        tmp[i] = s[i] + 0.5 * dt * k2[i]
    rb_derivative(tmp, u1, moment, omega_r, plant, wind, dist, k3)
    for i in range(RB_N):
        tmp[i] = s[i] + dt * k3[i]
    rb_derivative(tmp, u1, moment, omega_r, plant, wind, dist, k4)
    for i in range(RB_N):
        s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    n = math.sqrt(s[RB_QUAT] ** 2 + s[RB_QUAT + 1] ** 2 + s[RB_QUAT + 2] ** 2 + s[RB_QUAT + 3] ** 2)
    for i in range(4):
        s[RB_QUAT + i] /= n


@jit
def _write_view(x):
    """The paper's state (position, velocity, Euler angles and rates) of the rigid body."""
    s = x[X_RB : X_RB + RB_N]
    w, qx, qy, qz = s[RB_QUAT], s[RB_QUAT + 1], s[RB_QUAT + 2], s[RB_QUAT + 3]
    for i in range(3):
        x[Q_POS + i] = s[RB_POS + i]
        x[Q_VEL + i] = s[RB_VEL + i]
    roll = math.atan2(2.0 * (w * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    pitch = math.asin(min(max(2.0 * (w * qy - qz * qx), -1.0), 1.0))
    x[Q_EUL] = roll
    x[Q_EUL + 1] = pitch
    x[Q_EUL + 2] = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    p, q, r = s[RB_OMEGA], s[RB_OMEGA + 1], s[RB_OMEGA + 2]
    sr, cr = math.sin(roll), math.cos(roll)
    cp = max(math.cos(pitch), 1e-9)
    a = q * sr + r * cr
    x[Q_RATE] = p + a * math.sin(pitch) / cp
    x[Q_RATE + 1] = q * cr - r * sr
    x[Q_RATE + 2] = a / cp


@jit
def _init_from_view(x, plant, ground_down):
    """Set the rigid body, rotors (hover) and turbulence from the paper view, on the first step."""
    s = x[X_RB : X_RB + RB_N]
    for i in range(3):
        s[RB_POS + i] = x[Q_POS + i]
        s[RB_VEL + i] = x[Q_VEL + i]
    quat_from_euler(x[Q_EUL], x[Q_EUL + 1], x[Q_EUL + 2], s[RB_QUAT : RB_QUAT + 4])
    sr, cr = math.sin(x[Q_EUL]), math.cos(x[Q_EUL])
    sp, cp = math.sin(x[Q_EUL + 1]), math.cos(x[Q_EUL + 1])
    d_roll, d_pitch, d_yaw = x[Q_RATE], x[Q_RATE + 1], x[Q_RATE + 2]
    s[RB_OMEGA] = d_roll - sp * d_yaw
    s[RB_OMEGA + 1] = cr * d_pitch + sr * cp * d_yaw
    s[RB_OMEGA + 2] = -sr * d_pitch + cr * cp * d_yaw
    airborne = x[Q_POS + 2] < ground_down
    for i in range(4):  # airborne: the rotors start at hover thrust, as the paper plant's instant rotors would
        x[X_ROTOR + i] = 0.25 * plant[QUAD_MASS] * plant[QUAD_GRAVITY] if airborne else 0.0
    r = QUAD_N
    if plant[r + RP_TURB_ON] > 0.0:
        dryden_init(
            plant[r + RP_TURB : r + RP_TURB + TURB_N],
            plant[r + RP_SEED],
            x[X_TURB : X_TURB + TS_N],
            x[X_WORK + 5 * RB_N : X_WORK + 5 * RB_N + 4],
        )
    x[X_COUNT] = 0.0
    x[X_INIT] = 1.0
    _write_view(x)


@jit
def lag_rotors(x, act, plant, ground_down, dt):
    """First-order rotor thrusts toward the mixer's saturated commands; writes the realised actuation to ``act``.

    The mixer's ``act`` (U1, moments of the saturated rotor commands) is inverted to the four rotor
    commands, each thrust lags its command with the rotor time constant, and ground effect scales
    the thrusts; ``act`` then holds what the rotors deliver and their signed speed sum Omega_r.
    """
    arm = plant[QUAD_ARM]
    c = plant[QUAD_YAW_MOMENT]
    s13 = 0.5 * (act[ACT_U1] + act[ACT_MOMENT + 2] / c)
    s24 = 0.5 * (act[ACT_U1] - act[ACT_MOMENT + 2] / c)
    t = x[X_ROTOR : X_ROTOR + 4]
    tau = plant[QUAD_N + RP_TAU]
    alpha = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
    t_max = plant[QUAD_ROTOR_MAX]
    c1 = 0.5 * (s13 + act[ACT_MOMENT + 1] / arm)
    c3 = 0.5 * (s13 - act[ACT_MOMENT + 1] / arm)
    c4 = 0.5 * (s24 + act[ACT_MOMENT] / arm)
    c2 = 0.5 * (s24 - act[ACT_MOMENT] / arm)
    t[0] += alpha * (min(max(c1, 0.0), t_max) - t[0])
    t[1] += alpha * (min(max(c2, 0.0), t_max) - t[1])
    t[2] += alpha * (min(max(c3, 0.0), t_max) - t[2])
    t[3] += alpha * (min(max(c4, 0.0), t_max) - t[3])
    gain = 1.0
    height = ground_down - x[X_RB + RB_POS + 2]
    radius = plant[QUAD_N + RP_ROTOR_RADIUS]
    if plant[QUAD_N + RP_GROUND_EFFECT] > 0.0 and height < 1e300 and height < 10.0 * radius:
        ratio = radius / (4.0 * max(height, 0.5 * radius))
        gain = 1.0 / (1.0 - ratio * ratio)  # Cheeseman-Bennett
    f1, f2, f3, f4 = gain * t[0], gain * t[1], gain * t[2], gain * t[3]
    act[ACT_U1] = f1 + f2 + f3 + f4
    act[ACT_MOMENT + 0] = arm * (f4 - f2)
    act[ACT_MOMENT + 1] = arm * (f1 - f3)
    act[ACT_MOMENT + 2] = c * (t[0] + t[2] - t[1] - t[3])
    kf = plant[QUAD_KF]
    act[ACT_OMEGA_R] = math.sqrt(t[0] / kf) - math.sqrt(t[1] / kf) + math.sqrt(t[2] / kf) - math.sqrt(t[3] / kf)


@jit
def _ground_contact(x, ground_down):
    s = x[X_RB : X_RB + RB_N]
    if s[RB_POS + 2] < ground_down:
        return False
    # Resting on the skids: no penetration, no sliding, level, not rotating (yaw kept), as the paper plant.
    s[RB_POS + 2] = ground_down
    if s[RB_VEL + 2] > 0.0:
        s[RB_VEL + 2] = 0.0
    s[RB_VEL] = 0.0
    s[RB_VEL + 1] = 0.0
    w, qx, qy, qz = s[RB_QUAT], s[RB_QUAT + 1], s[RB_QUAT + 2], s[RB_QUAT + 3]
    yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    quat_from_euler(0.0, 0.0, yaw, s[RB_QUAT : RB_QUAT + 4])
    for i in range(3):
        s[RB_OMEGA + i] = 0.0
    return True


@jit
def realistic_step(x, act, plant, dist, ground_down, dt):
    """Advance the rigid body by ``dt`` with the mixer's commands in ``act``; returns ground contact."""
    if x[X_INIT] == 0.0:
        _init_from_view(x, plant, ground_down)
    lag_rotors(x, act, plant, ground_down, dt)
    r = QUAD_N
    wind = x[X_WIND : X_WIND + 3]
    for i in range(3):
        wind[i] = plant[r + RP_WIND + i]
    if plant[r + RP_TURB_ON] > 0.0:
        gust = x[X_GUST : X_GUST + 3]
        count = x[X_COUNT]
        if count % TURB_EVERY == 0.0:
            dryden_step(
                plant[r + RP_TURB : r + RP_TURB + TURB_N],
                plant[r + RP_SEED],
                count // TURB_EVERY,
                x[X_TURB : X_TURB + TS_N],
                gust,
                x[X_WORK + 5 * RB_N : X_WORK + 5 * RB_N + 4],
            )
        for i in range(3):
            wind[i] += gust[i]
    x[X_COUNT] += 1.0
    work = x[X_WORK : X_WORK + 5 * RB_N].reshape((5, RB_N))
    rb_rk4(
        x[X_RB : X_RB + RB_N],
        act[ACT_U1],
        act[ACT_MOMENT : ACT_MOMENT + 3],
        act[ACT_OMEGA_R],
        plant,
        wind,
        dist,
        dt,
        work,
    )
    grounded = _ground_contact(x, ground_down)
    _write_view(x)
    return grounded
