"""The onboard error-state EKF (sitl.estimator) on a hovering vehicle: consistency, glitches, bad input."""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from sitl import estimator as E
from sitl import sensors as S
from sitl.config import EstimatorConfig, SensorConfig
from sitl.estimator_io import estimator_params
from sitl.quaternion import quat_from_euler, quat_to_rotation

DT = 1e-3
G = 9.81
YAW = 0.4
HOVER = np.array([1.0, -2.0, -5.0])


@numba.njit(cache=False)
def _hover(sp, ep, n_steps, x0, vel, dx0, glitch, g_from, g_to, bad, b_from, b_to, est, sens, trace):
    """A vehicle at ``x0`` moving at constant ``vel`` (yaw YAW); the estimator starts off by ``dx0`` (15).

    Between steps ``g_from`` and ``g_to`` the position sensor sees the position plus ``glitch``;
    between ``b_from`` and ``b_to`` every sensor output is replaced by ``bad`` before it is fused.
    ``trace`` (n_steps, 3): the estimated position after each step.
    """
    S.sensors_init(sp, sens)
    q = np.zeros(4)
    quat_from_euler(dx0[6], dx0[7], YAW + dx0[8], q)  # a small-angle attitude error
    pos0 = x0 + dx0[0:3]
    E.estimator_init(ep, est, pos0, vel + dx0[3:6], q)
    for i in range(3):
        est[E.E_BA + i] = dx0[9 + i]
        est[E.E_BG + i] = dx0[12 + i]
    force = np.array([0.0, 0.0, -G])
    omega = np.zeros(3)
    n3 = np.zeros(3)
    pos = np.zeros(3)
    for k in range(n_steps):
        for i in range(3):
            pos[i] = x0[i] + vel[i] * (k + 1) * 1e-3 + (glitch[i] if g_from <= k < g_to else 0.0)
        S.sensors_step(sp, sens, float(k), pos, force, omega, n3)
        S.heading_step(sp, sens, float(k), YAW)
        if b_from <= k < b_to:
            for i in range(3):
                sens[S.SS_OUT_GYRO + i] = bad
                sens[S.SS_OUT_ACC + i] = bad
                sens[S.SS_OUT_POS + i] = bad
            sens[S.SS_OUT_BARO] = bad
            sens[S.SS_OUT_HEADING] = bad
        E.estimator_step(ep, est, sp, sens, float(k))
        for i in range(3):
            trace[k, i] = est[E.E_POS + i]


def _run(seed: int, n_steps: int, *, sensor: str = "rtk", dx0=None, glitch=(0.0, 0.0, 0.0),
         glitch_s=(0.0, 0.0), bad=0.0, bad_s=(0.0, 0.0), vel=(0.0, 0.0, 0.0),
         cfg: EstimatorConfig | None = None, scfg: SensorConfig | None = None):
    scfg = scfg or SensorConfig(position=sensor)  # type: ignore[arg-type]
    sp = S.sensor_params(scfg, seed, DT)
    ep = estimator_params(cfg or EstimatorConfig(), scfg, DT, G)
    est, sens, trace = np.zeros(E.E_N), np.zeros(S.SS_N), np.zeros((n_steps, 3))
    g0, g1 = (round(t / DT) for t in glitch_s)
    b0, b1 = (round(t / DT) for t in bad_s)
    dx = np.zeros(15) if dx0 is None else dx0
    _hover(sp, ep, n_steps, HOVER, np.array(vel, dtype=float), dx, np.array(glitch, dtype=float), g0, g1, bad, b0, b1,
           est, sens, trace)
    return est, sens, trace


def _chi2_band(dof: int) -> tuple[float, float]:
    """The 2.5 % and 97.5 % chi-square quantiles (Wilson-Hilferty; within 0.1 % at hundreds of dof)."""
    c = 2.0 / (9.0 * dof)
    return tuple(dof * (1.0 - c + z * math.sqrt(c)) ** 3 for z in (-1.959964, 1.959964))  # type: ignore[return-value]


def _error_state(est: np.ndarray) -> np.ndarray:
    """Truth minus estimate: position, velocity, NED attitude error (R_true = (I + [e]x) R_est)."""
    q_true = np.zeros(4)
    quat_from_euler(0.0, 0.0, YAW, q_true)
    r_true, r_est = np.zeros((3, 3)), np.zeros((3, 3))
    quat_to_rotation(q_true, r_true)
    quat_to_rotation(est[E.E_QUAT:E.E_QUAT + 4], r_est)
    d = r_true @ r_est.T
    th = 0.5 * np.array([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]])
    return np.concatenate([HOVER - est[E.E_POS:E.E_POS + 3], -est[E.E_VEL:E.E_VEL + 3], th])


def test_hover_error_is_consistent_with_the_covariance_over_50_seeds():
    """Average NEES of position, velocity and attitude over 50 seeded hovers, 8 s each, inside the chi-square
    95 % band; each run's start error is drawn from the filter's prior (biases included)."""
    ep = estimator_params(EstimatorConfig(), SensorConfig(), DT, G)
    p0 = np.diag(np.concatenate([ep[[E.EP_P0, E.EP_P0, E.EP_P0 + 1]], np.full(3, ep[E.EP_P0 + 2]),
                                 [ep[E.EP_P0 + 3], ep[E.EP_P0 + 3], ep[E.EP_P0 + 4]],
                                 np.full(3, ep[E.EP_P0_BA]), np.full(3, ep[E.EP_P0_BG])]))
    rng = np.random.default_rng(7)
    nees = []
    for seed in range(50):
        dx0 = rng.multivariate_normal(np.zeros(15), p0)
        # dx0 is the estimate's offset; the sensor biases start at 0, so the bias errors are -dx0[9:]
        est, _, _ = _run(seed, 8000, dx0=dx0)
        e = _error_state(est)
        p = est[E.E_P:E.E_P + 225].reshape(15, 15)[:9, :9]
        nees.append(float(e @ np.linalg.solve(p, e)))
        assert np.all(np.isfinite(est))
    lo, hi = (x / 50 for x in _chi2_band(9 * 50))
    assert lo <= np.mean(nees) <= hi, (np.mean(nees), lo, hi)


def test_a_5_m_glitch_is_gated_and_a_lasting_one_is_taken_then_left():
    # a 1 s glitch of 5 m: rejected by the gate, the estimate stays within 5 cm of the truth
    est, _, tr = _run(1, 8000, glitch=(5.0, 0.0, 0.0), glitch_s=(3.0, 4.0))
    assert np.all(np.isfinite(tr))
    assert np.max(np.abs(tr - HOVER)) < 0.05
    assert est[E.E_REJECTED] >= 9 and est[E.E_RESETS] == 0
    # a 4 s glitch: after reset_after_s (2 s) the position resets to the fixes; after the glitch it
    # resets back and is within 5 cm of the truth again 2.5 s later, never NaN
    est, _, tr = _run(2, 14000, glitch=(5.0, 0.0, 0.0), glitch_s=(3.0, 7.0))
    assert np.all(np.isfinite(tr)) and np.all(np.isfinite(est))
    assert est[E.E_RESETS] == 2
    k = round(6.0 / DT)
    assert abs(tr[k, 0] - (HOVER[0] + 5.0)) < 0.1  # it followed the fixes
    assert np.max(np.abs(tr[round(9.6 / DT):] - HOVER)) < 0.05  # and came back


def test_gnss_glitch_recovers_within_its_own_accuracy():
    _, _, tr = _run(3, 20000, sensor="gnss", glitch=(5.0, 0.0, 0.0), glitch_s=(5.0, 6.0))
    assert np.all(np.isfinite(tr))
    assert np.max(np.hypot(*(tr[round(10.0 / DT):, :2] - HOVER[:2]).T)) < 3.0  # GNSS's metre-size error


def test_nan_and_absurd_samples_are_dropped_and_counted():
    for bad in (math.nan, math.inf, 1e9):
        est, _, tr = _run(4, 6000, bad=bad, bad_s=(2.0, 2.5))
        assert np.all(np.isfinite(est)), bad
        assert est[E.E_DROPPED] == 500, bad  # every IMU sample of the window
        assert est[E.E_REJECTED] >= 25 + 5 + 5, bad  # baro 50 Hz, heading 10 Hz, RTK 10 Hz
        assert np.max(np.abs(tr - HOVER)) < 0.05, bad


def test_the_fix_latency_is_fused_against_the_delayed_estimate():
    """At 3 m/s, RTK's 50 ms latency is 15 cm: fused against the current estimate the position lags."""
    vel = (3.0, 0.0, 0.0)
    n = 6000
    truth_x = HOVER[0] + 3.0 * n * DT
    for seed in range(3):
        a, _, _ = _run(seed, n, vel=vel)
        b, _, _ = _run(seed, n, vel=vel, cfg=dataclasses.replace(EstimatorConfig(), delayed_fusion=False))
        assert abs(a[E.E_POS] - truth_x) < 0.03
        assert truth_x - b[E.E_POS] > 0.06
