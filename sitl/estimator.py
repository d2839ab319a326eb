"""The onboard estimator of a realistic quadrotor: a 15-state error-state EKF (docs/realism.md).

Nominal state: NED position ``p`` and velocity ``v``, attitude quaternion ``q`` (w, x, y, z, body
FRD -> NED), accelerometer bias ``b_a`` and gyro bias ``b_g``.  Error state (15): ``dp, dv, dth,
db_a, db_g`` with the attitude error in the NED frame (``R_true = (I + [dth]x) R``), so

    dp' = dv,   dv' = -[R f]x dth - R db_a - R n_a,   dth' = -R db_g - R n_g,   db' = n_w

(``f``, ``w``: bias-corrected specific force and rate).  The nominal state is integrated at the IMU
rate (every physics step); the covariance is predicted at ``covariance_rate_hz`` over the
interval's mean specific force (PX4's EKF2 likewise predicts its covariance at a lower rate than
the IMU's).  Updates are sequential scalar updates with an innovation gate (``gate_sigma``):

* the output the loops see (``estimate_view``) takes the position and velocity corrections in
  over ``output_time_constant_s`` (a residual that decays), as PX4 EKF2's output predictor's
  complementary filter (``EKF2_TAU_POS``, ``EKF2_TAU_VEL``, 0.25 s) smooths its corrections;
* position fix (mocap / RTK / GNSS), per axis, **against the estimate of the time the fix was
  taken** (``delayed_fusion``): a ring of past estimated positions, shifted by every later
  correction, gives the delayed position; the correction goes to the current state with the
  current covariance.  The approximation: the cross-covariance between the delayed and the
  current state is taken as the current covariance (the neglected part is the velocity
  uncertainty times the latency, about 1 mm for RTK's 50 ms);
* barometer height ``-p_z``; heading (magnetometer) yaw.

A fix rejected by the gate for ``reset_after_s`` in a row resets the position to the fix (as
EKF2's GNSS reset after its innovation checks time out).  IMU samples that are not finite or
beyond ``IMU_LIMITS`` (absurd, far beyond a touchdown) are dropped and counted (the last good
sample is used); other samples that are not finite or fail the gate are counted.  GNSS's slowly
correlated error is not a filter state: its R is white + correlated variance, and the covariance
is overconfident there.
The parameter rows are built by ``sitl.estimator_io``.
"""

from __future__ import annotations

import math

from autopilot.control._jit import jit

from .physics import Q_EUL, Q_POS, Q_RATE, Q_VEL
from .quaternion import quat_to_rotation, quat_yaw
from .sensors import (
    SP_BARO_EVERY,
    SP_HEADING_EVERY,
    SS_OUT_ACC,
    SS_OUT_BARO,
    SS_OUT_GYRO,
    SS_OUT_HEADING,
    SS_OUT_POS,
    SS_OUT_POS_STEP,
)

NX = 15
# |specific force| m/s^2, |rate| rad/s beyond which an IMU sample is absurd (dropped).  Not a MEMS range
# (16 g): the model's ground contact stops a vehicle within one 1 ms step, one sample of ~10^3-10^4 m/s^2
# that the estimator must integrate to stop with it.
IMU_LIMITS = (2.0e4, 100.0)

# Parameter row.
EP_ON = 0
EP_DT = 1
EP_COV_EVERY = 2
EP_Q_ACC = 3  # variance densities: accel / gyro white, accel / gyro bias walk
EP_Q_GYRO = 4
EP_Q_BA = 5
EP_Q_BG = 6
EP_R_POS_H = 7  # variances
EP_R_POS_V = 8
EP_R_BARO = 9
EP_R_HEADING = 10
EP_GATE = 11  # sigmas
EP_RESET_AFTER = 12  # fixes
EP_DELAYED = 13
EP_P0 = 14  # 6 variances: pos h, pos v, vel, tilt, yaw, (unused)
EP_P0_BA = 20
EP_P0_BG = 21
EP_GRAVITY = 22
EP_OUT_DECAY = 23  # per step: the output's position / velocity residual decays by this factor
EP_N = 24

# State row.
E_POS = 0
E_VEL = 3
E_QUAT = 6
E_BA = 10
E_BG = 13
E_OMEGA = 16  # 3: bias-corrected rate of the last good gyro sample
E_F = 19  # 3: bias-corrected specific force (body) of the last good sample
E_FSUM = 22  # 3: sum of the corrected specific force since the last covariance prediction
E_NSUM = 25
E_INIT = 26
E_LAST_FIX = 27  # the step the last fused or rejected fix was taken at
E_REJECT_RUN = 28  # rejected fixes in a row
E_DROPPED = 29  # IMU samples dropped (not finite or absurd)
E_REJECTED = 30  # samples rejected (not finite or failing the gate)
E_RESETS = 31
E_CORR = 32  # 3: the sum of every position correction (shifts the ring)
E_VTRUE = 35  # 3: scratch: the true velocity before a physics step
E_R = 38  # 9: scratch rotation
E_AF = 47  # 3: scratch R f
E_PAST = 50  # 3: scratch delayed position
E_RESID = 53  # 6: output residual (position, velocity): the output is the filter state less it
E_SCR = 59  # 2 x NX scratch (gain, P h)
E_P = E_SCR + 2 * NX
E_TMP = E_P + NX * NX  # 2 x NX x NX scratch of the covariance prediction
RING_N = 256  # past estimated positions, one per physics step: the longest latency fused, steps
E_RING = E_TMP + 2 * NX * NX
E_N = E_RING + 3 * RING_N


@jit
def estimator_init(params, est, pos, vel, quat):
    """Start at ``pos``, ``vel``, ``quat`` with zero biases and the prior covariance of ``params``."""
    for i in range(E_N):
        est[i] = 0.0
    for i in range(3):
        est[E_POS + i] = pos[i]
        est[E_VEL + i] = vel[i]
    for i in range(4):
        est[E_QUAT + i] = quat[i]
    est[E_F + 2] = -params[EP_GRAVITY]
    p = est[E_P : E_P + NX * NX].reshape((NX, NX))
    diag = (params[EP_P0], params[EP_P0], params[EP_P0 + 1], params[EP_P0 + 2], params[EP_P0 + 2],
            params[EP_P0 + 2], params[EP_P0 + 3], params[EP_P0 + 3], params[EP_P0 + 4])
    for i in range(9):
        p[i, i] = diag[i]
    for i in range(3):
        p[9 + i, 9 + i] = params[EP_P0_BA]
        p[12 + i, 12 + i] = params[EP_P0_BG]
    est[E_LAST_FIX] = -1.0
    for k in range(RING_N):
        for i in range(3):
            est[E_RING + 3 * k + i] = pos[i]
    est[E_INIT] = 1.0


@jit
def _apply_f(src, dst, r, a, dt):
    """``dst = F src`` with ``F = I + A dt`` of the error dynamics (module docstring); a = R f."""
    for c in range(NX):
        for i in range(NX):
            dst[i, c] = src[i, c]
        for i in range(3):
            dst[i, c] += dt * src[3 + i, c]
        t0, t1, t2 = src[6, c], src[7, c], src[8, c]
        cross0 = a[2] * t1 - a[1] * t2  # -[a]x th
        cross1 = a[0] * t2 - a[2] * t0
        cross2 = a[1] * t0 - a[0] * t1
        dst[3, c] += dt * (cross0 - (r[0, 0] * src[9, c] + r[0, 1] * src[10, c] + r[0, 2] * src[11, c]))
        dst[4, c] += dt * (cross1 - (r[1, 0] * src[9, c] + r[1, 1] * src[10, c] + r[1, 2] * src[11, c]))
        dst[5, c] += dt * (cross2 - (r[2, 0] * src[9, c] + r[2, 1] * src[10, c] + r[2, 2] * src[11, c]))
        for i in range(3):
            dst[6 + i, c] -= dt * (r[i, 0] * src[12, c] + r[i, 1] * src[13, c] + r[i, 2] * src[14, c])


@jit
def _predict_covariance(params, est, r, a, dt):
    """``P = F P F^T + Q`` over ``dt``."""
    p = est[E_P : E_P + NX * NX].reshape((NX, NX))
    tmp = est[E_TMP : E_TMP + 2 * NX * NX].reshape((2, NX, NX))
    b = tmp[0]
    c = tmp[1]
    _apply_f(p, b, r, a, dt)  # B = F P
    for i in range(NX):
        for j in range(NX):
            c[i, j] = b[j, i]
    _apply_f(c, b, r, a, dt)  # F (F P)^T = F P F^T (symmetric)
    for i in range(NX):
        for j in range(i, NX):
            s = 0.5 * (b[i, j] + b[j, i])
            p[i, j] = s
            p[j, i] = s
    qs = (params[EP_Q_ACC], params[EP_Q_GYRO], params[EP_Q_BA], params[EP_Q_BG])
    for k in range(4):
        for i in range(3):
            p[3 + 3 * k + i, 3 + 3 * k + i] += qs[k] * dt


@jit
def _inject(est, dx):
    """Add the error-state correction ``dx`` to the nominal state (attitude: ``q = dq(dth) q``).

    The output (``estimate_view``) takes the position and velocity corrections in gradually.
    """
    for i in range(3):
        est[E_RESID + i] += dx[i]
        est[E_RESID + 3 + i] += dx[3 + i]
        est[E_POS + i] += dx[i]
        est[E_CORR + i] += dx[i]
        est[E_VEL + i] += dx[3 + i]
        est[E_BA + i] += dx[9 + i]
        est[E_BG + i] += dx[12 + i]
    hx, hy, hz = 0.5 * dx[6], 0.5 * dx[7], 0.5 * dx[8]
    q = est[E_QUAT : E_QUAT + 4]
    w, x, y, z = q[0], q[1], q[2], q[3]
    q[0] = w - hx * x - hy * y - hz * z
    q[1] = x + hx * w + hy * z - hz * y
    q[2] = y - hx * z + hy * w + hz * x
    q[3] = z + hx * y - hy * x + hz * w
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] /= n


@jit
def _innovation_ok(est, i0, h0, h1, h2, y, r, gate):
    """The innovation ``y`` of a scalar measurement with H = (h0, h1, h2) at entries i0.. passes the gate."""
    p = est[E_P : E_P + NX * NX].reshape((NX, NX))
    s = r
    h = (h0, h1, h2)
    for a in range(3):
        for b in range(3):
            s += h[a] * p[i0 + a, i0 + b] * h[b]
    return math.isfinite(y) and s > 0.0 and y * y <= gate * gate * s


@jit
def _update(est, i0, h0, h1, h2, y, r):
    """Scalar Kalman update: H has (h0, h1, h2) at error-state entries i0, i0 + 1, i0 + 2."""
    p = est[E_P : E_P + NX * NX].reshape((NX, NX))
    ph = est[E_SCR : E_SCR + NX]
    dx = est[E_SCR + NX : E_SCR + 2 * NX]
    for i in range(NX):
        ph[i] = p[i, i0] * h0 + p[i, i0 + 1] * h1 + p[i, i0 + 2] * h2
    s = r + h0 * ph[i0] + h1 * ph[i0 + 1] + h2 * ph[i0 + 2]
    for i in range(NX):
        dx[i] = ph[i] * y / s
    for i in range(NX):
        for j in range(NX):
            p[i, j] -= ph[i] * ph[j] / s
    _inject(est, dx)


@jit
def _scalar(est, i0, h0, h1, h2, y, r, gate):
    if _innovation_ok(est, i0, h0, h1, h2, y, r, gate):
        _update(est, i0, h0, h1, h2, y, r)
    else:
        est[E_REJECTED] += 1.0


@jit
def _fuse_position(params, est, fix, taken, step):
    """A position fix taken at step ``taken``: gate the three axes together, fuse them one by one."""
    est[E_LAST_FIX] = taken
    age = step - taken
    slot = E_RING + 3 * int(taken % RING_N)
    delayed = params[EP_DELAYED] > 0.0 and 0.0 <= age < RING_N
    past = est[E_PAST : E_PAST + 3]  # the estimate when the fix was taken, less the corrections since
    for i in range(3):
        past[i] = est[E_RING + 3 * int(step % RING_N) + i] if not delayed else est[slot + i]
    gate = params[EP_GATE]
    r = (params[EP_R_POS_H], params[EP_R_POS_H], params[EP_R_POS_V])
    y0 = fix[0] - past[0] - est[E_CORR]
    y1 = fix[1] - past[1] - est[E_CORR + 1]
    y2 = fix[2] - past[2] - est[E_CORR + 2]
    ok = (
        _innovation_ok(est, 0, 1.0, 0.0, 0.0, y0, r[0], gate)
        and _innovation_ok(est, 0, 0.0, 1.0, 0.0, y1, r[1], gate)
        and _innovation_ok(est, 0, 0.0, 0.0, 1.0, y2, r[2], gate)
    )
    if ok:
        est[E_REJECT_RUN] = 0.0
        _update(est, 0, 1.0, 0.0, 0.0, y0, r[0])  # each axis against the state the previous ones corrected
        _update(est, 0, 0.0, 1.0, 0.0, fix[1] - past[1] - est[E_CORR + 1], r[1])
        _update(est, 0, 0.0, 0.0, 1.0, fix[2] - past[2] - est[E_CORR + 2], r[2])
        return
    est[E_REJECTED] += 1.0
    if not (math.isfinite(y0) and math.isfinite(y1) and math.isfinite(y2)):
        return
    est[E_REJECT_RUN] += 1.0
    if est[E_REJECT_RUN] >= params[EP_RESET_AFTER]:  # the fixes moved for good: reset the position to them
        p = est[E_P : E_P + NX * NX].reshape((NX, NX))
        ys = (y0, y1, y2)
        for i in range(3):
            est[E_POS + i] += ys[i]
            est[E_CORR + i] += ys[i]
            for j in range(NX):
                p[i, j] = 0.0
                p[j, i] = 0.0
            p[i, i] = r[i]
        est[E_REJECT_RUN] = 0.0
        est[E_RESETS] += 1.0


@jit
def estimator_step(params, est, sens_params, sens, step):
    """Advance the estimate by one IMU sample (physics step ``step``) and fuse what arrived.

    ``sens``: the vehicle's ``sitl.sensors`` state after its step (``SS_OUT_*``).
    """
    dt = params[EP_DT]
    ok = True
    for i in range(3):
        g = sens[SS_OUT_GYRO + i]
        f = sens[SS_OUT_ACC + i]
        ok = ok and math.isfinite(g) and math.isfinite(f) and abs(f) <= IMU_LIMITS[0] and abs(g) <= IMU_LIMITS[1]
    if ok:
        for i in range(3):
            est[E_OMEGA + i] = sens[SS_OUT_GYRO + i] - est[E_BG + i]
            est[E_F + i] = sens[SS_OUT_ACC + i] - est[E_BA + i]
    else:
        est[E_DROPPED] += 1.0
    rr = est[E_R : E_R + 9].reshape((3, 3))
    q = est[E_QUAT : E_QUAT + 4]
    quat_to_rotation(q, rr)
    a0 = rr[0, 0] * est[E_F] + rr[0, 1] * est[E_F + 1] + rr[0, 2] * est[E_F + 2]
    a1 = rr[1, 0] * est[E_F] + rr[1, 1] * est[E_F + 1] + rr[1, 2] * est[E_F + 2]
    a2 = rr[2, 0] * est[E_F] + rr[2, 1] * est[E_F + 1] + rr[2, 2] * est[E_F + 2] + params[EP_GRAVITY]
    acc = (a0, a1, a2)
    for i in range(3):
        est[E_POS + i] += dt * est[E_VEL + i] + 0.5 * dt * dt * acc[i]
        est[E_VEL + i] += dt * acc[i]
        est[E_FSUM + i] += est[E_F + i]
    hx, hy, hz = 0.5 * dt * est[E_OMEGA], 0.5 * dt * est[E_OMEGA + 1], 0.5 * dt * est[E_OMEGA + 2]
    w, x, y, z = q[0], q[1], q[2], q[3]  # q = q (1, w dt / 2): body rates
    q[0] = w - x * hx - y * hy - z * hz
    q[1] = x + w * hx + y * hz - z * hy
    q[2] = y + w * hy + z * hx - x * hz
    q[3] = z + w * hz + x * hy - y * hx
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] /= n
    est[E_NSUM] += 1.0
    if est[E_NSUM] >= params[EP_COV_EVERY]:
        quat_to_rotation(q, rr)
        k = 1.0 / est[E_NSUM]
        f0, f1, f2 = est[E_FSUM] * k, est[E_FSUM + 1] * k, est[E_FSUM + 2] * k
        af = est[E_AF : E_AF + 3]
        for i in range(3):
            af[i] = rr[i, 0] * f0 + rr[i, 1] * f1 + rr[i, 2] * f2
        _predict_covariance(params, est, rr, af, est[E_NSUM] * dt)
        est[E_NSUM] = 0.0
        for i in range(3):
            est[E_FSUM + i] = 0.0
    slot = E_RING + 3 * int(step % RING_N)
    for i in range(3):
        est[slot + i] = est[E_POS + i] - est[E_CORR + i]
    for i in range(6):
        est[E_RESID + i] *= params[EP_OUT_DECAY]
    _fuse(params, est, sens_params, sens, step)


@jit
def _fuse(params, est, sens_params, sens, step):
    gate = params[EP_GATE]
    if step % sens_params[SP_BARO_EVERY] == 0.0:
        _scalar(est, 0, 0.0, 0.0, -1.0, sens[SS_OUT_BARO] + est[E_POS + 2], params[EP_R_BARO], gate)
    if step % sens_params[SP_HEADING_EVERY] == 0.0:
        q = est[E_QUAT : E_QUAT + 4]
        w, x, y, z = q[0], q[1], q[2], q[3]
        r00 = 1.0 - 2.0 * (y * y + z * z)
        r10 = 2.0 * (x * y + w * z)
        r20 = 2.0 * (x * z - w * y)
        d = max(r00 * r00 + r10 * r10, 1e-6)
        e = sens[SS_OUT_HEADING] - quat_yaw(q)
        e = math.atan2(math.sin(e), math.cos(e)) if abs(sens[SS_OUT_HEADING]) <= 3.1416 else math.nan
        _scalar(est, 6, -r20 * r00 / d, -r20 * r10 / d, 1.0, e, params[EP_R_HEADING], gate)
    taken = sens[SS_OUT_POS_STEP]
    if taken > est[E_LAST_FIX]:
        _fuse_position(params, est, sens[SS_OUT_POS : SS_OUT_POS + 3], taken, step)


@jit
def estimate_view(est, out):
    """The estimate as the paper's state view (``Q_POS``, ``Q_VEL``, ``Q_EUL``, ``Q_RATE``) into ``out``."""
    q = est[E_QUAT : E_QUAT + 4]
    w, qx, qy, qz = q[0], q[1], q[2], q[3]
    for i in range(3):
        out[Q_POS + i] = est[E_POS + i] - est[E_RESID + i]
        out[Q_VEL + i] = est[E_VEL + i] - est[E_RESID + 3 + i]
    roll = math.atan2(2.0 * (w * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    pitch = math.asin(min(max(2.0 * (w * qy - qz * qx), -1.0), 1.0))
    out[Q_EUL] = roll
    out[Q_EUL + 1] = pitch
    out[Q_EUL + 2] = quat_yaw(q)
    p, qq, r = est[E_OMEGA], est[E_OMEGA + 1], est[E_OMEGA + 2]
    sr, cr = math.sin(roll), math.cos(roll)
    cp = max(math.cos(pitch), 1e-9)
    a = qq * sr + r * cr
    out[Q_RATE] = p + a * math.sin(pitch) / cp
    out[Q_RATE + 1] = qq * cr - r * sr
    out[Q_RATE + 2] = a / cp


@jit
def position_sigma(est, out):
    """The position's standard deviations (3) from the covariance."""
    for i in range(3):
        out[i] = math.sqrt(max(est[E_P + i * NX + i], 0.0))

