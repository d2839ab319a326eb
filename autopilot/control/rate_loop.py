"""Onboard attitude cascade for a vehicle with rotor lag: attitude P -> body-rate PID -> computed torque.

The structure of PX4's ``mc_att_control`` + ``mc_rate_control``: the quaternion attitude error
``q_e = q^-1 q_sp`` gives the body-rate setpoint ``w_sp = K_att * 2 sgn(q_e.w) q_e.xyz`` plus the
setpoint's own rate (feed-forward, rotated into the body), clipped to ``rate_max``; a rate PID
with the derivative on the measured rate (filtered, as PX4's ``IMU_DGYRO_CUTOFF``) gives the
body angular acceleration ``a = K_p (w_sp - w) + I - K_d w'``; the moment is ``I_n a + w x I_n w``
with the nominal inertia ``I_n`` (the computed-torque step).

Design for a first-order rotor lag ``1 / (tau s + 1)`` on the moment (docs/realism.md, "The
onboard attitude loop"): with ``K_d = K_p tau_d`` (``rate_lead_s`` = the design time constant
tau_d) the rate loop's closed-loop characteristic polynomial is ``tau s^2 + (1 + g K_p tau_d) s +
g K_p`` for a true/nominal inertia ratio g.  At tau = tau_d its discriminant is
``(1 - g K_p tau)^2 >= 0``: both poles are real for every g (at g = 1 they are -1/tau and -K_p).
The attitude P then sees a rate loop of two real poles and is chosen a quarter of K_p or less.

Pure numba, no state of its own: the caller passes a gain vector (``ONB_*``, ``OnboardAttitudeGains.pack``)
and a state vector (``OS_*``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from ._jit import jit

# Packed gains.
ONB_LAW = 0  # 0: the attitude SMC (sitl.rigid_body.euler_to_body_moment), 1: this cascade
ONB_ATT_P = 1  # 3: roll, pitch, yaw attitude P, 1/s
ONB_RATE_P = 4  # 3: rate P, 1/s (angular acceleration per rate error)
ONB_RATE_I = 7  # 3: rate I, 1/s^2
ONB_RATE_D = 10  # 3: rate D, s (= rate P x rate_lead_s)
ONB_RATE_MAX = 13  # 3: body-rate setpoint limit, rad/s
ONB_I_LIMIT = 16  # rate integrator bound, rad/s^2
ONB_DGYRO_CUTOFF = 17  # Hz, low-pass of the rate derivative
ONB_ATT_I = 18  # 3: attitude I, 1/s^2 (type 2 against a ramp setpoint: the heading of a turning follower)
ONB_ATT_I_LIMIT = 21  # attitude integrator bound, rad/s
ONB_D_SETPOINT = 22  # weight of the rate setpoint in the D term: 0 PX4's (measurement only), 1 the error
ONB_N = 23

LAW_SMC = 0.0
LAW_CASCADE = 1.0

# State.
OS_INTEGRAL = 0  # 3
OS_PREV_RATE = 3  # 3: the previous w - d w_sp (d: ONB_D_SETPOINT)
OS_DRATE = 6  # 3: its filtered derivative
OS_PRIMED = 9  # 0 until the first step has stored a rate
OS_ATT_INTEGRAL = 10  # 3: attitude integrator, rad/s
OS_SATURATED = 13  # 3: +1 / -1 where the mixer clipped the last moment up / down (PX4's saturation status)
OS_N = 16


@dataclass(frozen=True)
class OnboardAttitudeGains:
    """The realistic vehicle's onboard attitude loop (``[plant.realistic.onboard]``, docs/realism.md).

    Defaults: the design of docs/realism.md for a rotor time constant of 30 ms.
    """

    law: Literal["cascade", "smc"] = "cascade"  # "smc": the attitude SMC of [gains.attitude] (rotor lag ignored)
    tilt_p: float = field(default=20.0, metadata={"gt": 0.0, "le": 1000.0, "unit": "1/s"})  # roll/pitch attitude P
    yaw_p: float = field(default=10.0, metadata={"gt": 0.0, "le": 1000.0, "unit": "1/s"})  # yaw attitude P
    tilt_i: float = field(default=0.0, metadata={"ge": 0.0, "le": 1.0e4, "unit": "1/s²"})  # roll/pitch attitude I
    yaw_i: float = field(default=3.0, metadata={"ge": 0.0, "le": 1.0e4, "unit": "1/s²"})  # yaw attitude I
    attitude_integrator_limit: float = field(default=1.5, metadata={"ge": 0.0, "le": 100.0, "unit": "rad/s"})  # bound
    tilt_rate_p: float = field(default=80.0, metadata={"gt": 0.0, "le": 1.0e4, "unit": "1/s"})  # roll/pitch rate P
    tilt_rate_i: float = field(default=20.0, metadata={"ge": 0.0, "le": 1.0e5, "unit": "1/s²"})  # roll/pitch rate I
    yaw_rate_p: float = field(default=40.0, metadata={"gt": 0.0, "le": 1.0e4, "unit": "1/s"})  # yaw rate P
    yaw_rate_i: float = field(default=5.0, metadata={"ge": 0.0, "le": 1.0e5, "unit": "1/s²"})  # yaw rate I
    rate_lead_s: float = field(default=0.03, metadata={"ge": 0.0, "le": 1.0})  # rate D / rate P: the design rotor lag
    rate_max_radps: float = field(default=3.8, metadata={"gt": 0.0, "le": 100.0})  # PX4 MC_ROLLRATE_MAX 220 deg/s
    yaw_rate_max_radps: float = field(default=3.5, metadata={"gt": 0.0, "le": 100.0})  # PX4 MC_YAWRATE_MAX 200 deg/s
    integrator_limit: float = field(default=20.0, metadata={"ge": 0.0, "le": 1.0e4, "unit": "rad/s²"})  # rate I bound
    dgyro_cutoff_hz: float = field(default=30.0, metadata={"gt": 0.0, "le": 1000.0})  # PX4 IMU_DGYRO_CUTOFF
    rate_d_setpoint_weight: float = field(default=1.0, metadata={"ge": 0.0, "le": 1.0})  # 0: D on the rate only

    def pack(self) -> np.ndarray:
        out = np.zeros(ONB_N)
        out[ONB_LAW] = LAW_CASCADE if self.law == "cascade" else LAW_SMC
        out[ONB_ATT_P : ONB_ATT_P + 3] = self.tilt_p, self.tilt_p, self.yaw_p
        out[ONB_RATE_P : ONB_RATE_P + 3] = self.tilt_rate_p, self.tilt_rate_p, self.yaw_rate_p
        out[ONB_RATE_I : ONB_RATE_I + 3] = self.tilt_rate_i, self.tilt_rate_i, self.yaw_rate_i
        out[ONB_RATE_D : ONB_RATE_D + 3] = out[ONB_RATE_P : ONB_RATE_P + 3] * self.rate_lead_s
        out[ONB_RATE_MAX : ONB_RATE_MAX + 3] = self.rate_max_radps, self.rate_max_radps, self.yaw_rate_max_radps
        out[ONB_I_LIMIT] = self.integrator_limit
        out[ONB_DGYRO_CUTOFF] = self.dgyro_cutoff_hz
        out[ONB_ATT_I : ONB_ATT_I + 3] = self.tilt_i, self.tilt_i, self.yaw_i
        out[ONB_ATT_I_LIMIT] = self.attitude_integrator_limit
        out[ONB_D_SETPOINT] = self.rate_d_setpoint_weight
        return out


@jit
def _quat_mul(a0, a1, a2, a3, b0, b1, b2, b3):
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@jit
def _dcm_z(w, x, y, z):
    """The body z axis in the world: third column of the rotation of (w, x, y, z)."""
    return 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)


@jit
def attitude_rate_setpoint(q, sp_euler, sp_euler_rate, gains, state, dt, integrate, out_rate):
    """Body-rate setpoint of the attitude P (PX4's ``AttitudeControl``) into ``out_rate`` (3,).

    ``q``: attitude (w, x, y, z), body FRD -> NED; ``sp_euler``: ZYX setpoint; ``sp_euler_rate``:
    its Euler-rate feed-forward, turned into setpoint-body rates and rotated into the body.
    ``state`` (OS_N): its integrator is advanced by ``dt`` when ``integrate``.
    """
    cr, sr = math.cos(0.5 * sp_euler[0]), math.sin(0.5 * sp_euler[0])
    cp, sp = math.cos(0.5 * sp_euler[1]), math.sin(0.5 * sp_euler[1])
    cy, sy = math.cos(0.5 * sp_euler[2]), math.sin(0.5 * sp_euler[2])
    s0 = cr * cp * cy + sr * sp * sy
    s1 = sr * cp * cy - cr * sp * sy
    s2 = cr * sp * cy + sr * cp * sy
    s3 = cr * cp * sy - sr * sp * cy
    # PX4's tilt priority: the reduced setpoint q_red turns the thrust axis onto the setpoint's by
    # the shortest rotation; the yaw about it is then added with the weight yaw_p / tilt_p.
    zx, zy, zz = _dcm_z(q[0], q[1], q[2], q[3])
    # The setpoint's roll and pitch tilt the thrust axis about the vehicle's *current* heading: the
    # companion computes them so ((50)-(52), position.thrust_attitude) with its measured yaw.  Taking
    # them about the yaw setpoint instead rotates the thrust by the yaw error, and once the mixer
    # drops yaw at the rotor limits the position loop's gain turns with it (GNSS: followers diverged).
    psi = math.atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
    c_phi, s_phi = math.cos(sp_euler[0]), math.sin(sp_euler[0])
    c_th, s_th = math.cos(sp_euler[1]), math.sin(sp_euler[1])
    c_psi, s_psi = math.cos(psi), math.sin(psi)
    dx = c_psi * s_th * c_phi + s_psi * s_phi
    dy_ = s_psi * s_th * c_phi - c_psi * s_phi
    dz = c_th * c_phi
    cx, cy_, cz = zy * dz - zz * dy_, zz * dx - zx * dz, zx * dy_ - zy * dx
    dot = zx * dx + zy * dy_ + zz * dz
    if dot > -1.0 + 1e-9:  # the shortest rotation e_z -> e_z_d, applied in the world frame
        r0, r1, r2, r3 = 1.0 + dot, cx, cy_, cz
        n = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
        r0, r1, r2, r3 = _quat_mul(r0 / n, r1 / n, r2 / n, r3 / n, q[0], q[1], q[2], q[3])
    else:  # thrust axes opposite: full attitude control
        r0, r1, r2, r3 = s0, s1, s2, s3
    m0, _, _, m3 = _quat_mul(r0, -r1, -r2, -r3, s0, s1, s2, s3)  # q_red^-1 q_sp: a rotation about z
    if m0 < 0.0:
        m0, m3 = -m0, -m3
    yaw_w = min(max(gains[ONB_ATT_P + 2] / gains[ONB_ATT_P], 0.0), 1.0)
    half = yaw_w * math.atan2(m3, m0)
    s0, s1, s2, s3 = _quat_mul(r0, r1, r2, r3, math.cos(half), 0.0, 0.0, math.sin(half))
    e0, e1, e2, e3 = _quat_mul(q[0], -q[1], -q[2], -q[3], s0, s1, s2, s3)  # q^-1 q_d
    sign = 2.0 if e0 >= 0.0 else -2.0
    # Euler-rate feed-forward -> body rates of the setpoint frame
    roll, pitch = sp_euler[0], sp_euler[1]
    dr, dp, dy = sp_euler_rate[0], sp_euler_rate[1], sp_euler_rate[2]
    f0 = dr - math.sin(pitch) * dy
    f1 = math.cos(roll) * dp + math.sin(roll) * math.cos(pitch) * dy
    f2 = -math.sin(roll) * dp + math.cos(roll) * math.cos(pitch) * dy
    # rotate into the body: q_e f q_e^-1
    t0, t1, t2, t3 = _quat_mul(e0, e1, e2, e3, 0.0, f0, f1, f2)
    _, b1, b2, b3 = _quat_mul(t0, t1, t2, t3, e0, -e1, -e2, -e3)
    k = gains[ONB_ATT_P]  # one gain on the mixed error, as PX4 (the yaw gain is in the weight)
    out_rate[0] = k * sign * e1 + b1
    out_rate[1] = k * sign * e2 + b2
    out_rate[2] = k * sign * e3 + b3
    i_lim = gains[ONB_ATT_I_LIMIT]
    for i in range(3):
        err = sign * (e1 if i == 0 else (e2 if i == 1 else e3))
        out_rate[i] += state[OS_ATT_INTEGRAL + i]
        if integrate and err * state[OS_SATURATED + i] <= 0.0:
            v = state[OS_ATT_INTEGRAL + i] + gains[ONB_ATT_I + i] * err * dt
            state[OS_ATT_INTEGRAL + i] = min(max(v, -i_lim), i_lim)
        lim = gains[ONB_RATE_MAX + i]
        out_rate[i] = min(max(out_rate[i], -lim), lim)


@jit
def rate_pid_moment(omega, rate_sp, inertia, gains, state, dt, integrate, out_moment):
    """Body moment of the rate PID and the computed-torque step (PX4's ``RateControl``) into ``out_moment``.

    ``omega``: measured body rates (p, q, r); ``inertia``: nominal (I_x, I_y, I_z); ``state``
    (OS_N) is advanced by ``dt``; ``integrate`` False holds the integrator (on the ground).
    """
    alpha = 1.0 - math.exp(-2.0 * math.pi * gains[ONB_DGYRO_CUTOFF] * dt)
    lim = gains[ONB_I_LIMIT]
    acc0 = 0.0
    acc1 = 0.0
    acc2 = 0.0
    w_sp = gains[ONB_D_SETPOINT]
    for i in range(3):
        y = omega[i] - w_sp * rate_sp[i]
        if state[OS_PRIMED] != 0.0 and dt > 0.0:
            state[OS_DRATE + i] += alpha * ((y - state[OS_PREV_RATE + i]) / dt - state[OS_DRATE + i])
        state[OS_PREV_RATE + i] = y
        err = rate_sp[i] - omega[i]
        a = gains[ONB_RATE_P + i] * err + state[OS_INTEGRAL + i] - gains[ONB_RATE_D + i] * state[OS_DRATE + i]
        if integrate and err * state[OS_SATURATED + i] <= 0.0:  # no wind-up into a clipped moment
            v = state[OS_INTEGRAL + i] + gains[ONB_RATE_I + i] * err * dt
            state[OS_INTEGRAL + i] = min(max(v, -lim), lim)
        if i == 0:
            acc0 = a
        elif i == 1:
            acc1 = a
        else:
            acc2 = a
    state[OS_PRIMED] = 1.0
    p, q, r = omega[0], omega[1], omega[2]
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    out_moment[0] = ix * acc0 + (iz - iy) * q * r
    out_moment[1] = iy * acc1 + (ix - iz) * r * p
    out_moment[2] = iz * acc2 + (iy - ix) * p * q


@jit
def note_saturation(commanded, realised, state):
    """Record per axis whether the mixer clipped the commanded moment (its direction), for the anti-wind-up."""
    for i in range(3):
        d = commanded[i] - realised[i]
        tol = 1e-9 * (1.0 + abs(commanded[i]))
        state[OS_SATURATED + i] = 1.0 if d > tol else (-1.0 if d < -tol else 0.0)


@jit
def reset_rate_state(state):
    for i in range(OS_N):
        state[i] = 0.0
