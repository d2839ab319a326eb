"""Sensor models (sitl.sensors) against their parameters: noise sigma, bias walk, rate, latency."""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from sitl import sensors as S
from sitl.config import SensorConfig

DT = 1e-3


@numba.njit(cache=False)
def _run(params, n_steps, pos0, vel, force, omega, out_gyro, out_acc, out_pos, out_pos_step, state):
    """Fly the sensors over a straight line ``pos0 + vel t``; record every step's outputs."""
    S.sensors_init(params, state)
    n3 = np.zeros(3)
    pos = np.zeros(3)
    for k in range(n_steps):
        for i in range(3):
            pos[i] = pos0[i] + vel[i] * k * 1e-3
        S.sensors_step(params, state, float(k), pos, force, omega, n3)
        for i in range(3):
            out_gyro[k, i] = state[S.SS_OUT_GYRO + i]
            out_acc[k, i] = state[S.SS_OUT_ACC + i]
            out_pos[k, i] = state[S.SS_OUT_POS + i]
        out_pos_step[k] = state[S.SS_OUT_POS_STEP]


def _fly(cfg: SensorConfig, seed: int, n_steps: int, vel=(0.0, 0.0, 0.0)) -> dict[str, np.ndarray]:
    params = S.sensor_params(cfg, seed, DT)
    out: dict[str, np.ndarray] = {name: np.zeros((n_steps, 3)) for name in ("gyro", "acc", "pos")}
    out["pos_step"] = np.zeros(n_steps)
    state = np.zeros(S.SS_N)
    omega = np.array([0.1, -0.2, 0.3])
    force = np.array([0.0, 0.0, -9.81])
    _run(
        params,
        n_steps,
        np.zeros(3),
        np.array(vel),
        force,
        omega,
        out["gyro"],
        out["acc"],
        out["pos"],
        out["pos_step"],
        state,
    )
    out["gyro"] -= omega
    out["acc"] -= force
    return out


def test_imu_white_noise_sigma_matches_its_density() -> None:
    cfg = dataclasses.replace(SensorConfig(), gyro_bias_walk=0.0, accel_bias_walk=0.0)
    run = _fly(cfg, 11, 20000)
    n = run["gyro"].size
    bound = 5.0 / math.sqrt(2 * n)  # relative standard error of a sample std
    assert abs(run["gyro"].std() / (cfg.gyro_noise_density / math.sqrt(DT)) - 1.0) < bound
    assert abs(run["acc"].std() / (cfg.accel_noise_density / math.sqrt(DT)) - 1.0) < bound
    assert abs(run["gyro"].mean()) < 5.0 * cfg.gyro_noise_density / math.sqrt(DT) / math.sqrt(n)


def test_gyro_bias_walk_grows_as_sqrt_time_over_seeds() -> None:
    cfg = dataclasses.replace(SensorConfig(), gyro_noise_density=0.0, gyro_bias_walk=1e-3)
    n_seeds, n_steps = 400, 4000
    ends = np.array([_fly(cfg, seed, n_steps)["gyro"][-1] for seed in range(n_seeds)])  # bias at ~4 s
    expected = cfg.gyro_bias_walk * math.sqrt((n_steps - 1) * DT)
    bound = 5.0 / math.sqrt(2 * ends.size)
    assert abs(ends.std() / expected - 1.0) < bound, (ends.std(), expected)


def test_rtk_fix_rate_latency_and_noise() -> None:
    cfg = SensorConfig(position="rtk")
    sh, sv, _, _, _, rate, latency = S.POSITION_PRESETS["rtk"]
    run = _fly(cfg, 5, 20000, vel=(1.0, 0.0, 0.0))
    taken = run["pos_step"]
    assert np.all(taken[: round(latency / DT)] == -1.0)  # nothing before the first fix arrives
    updates = np.flatnonzero(np.diff(taken) > 0) + 1
    assert len(updates) == round(20000 * DT * rate)  # 10 Hz over 20 s (the last arrives 50 ms before the end)
    # each fix arrives exactly its latency after it was taken, and was taken on the rate's grid
    assert np.all(updates - taken[updates] == round(latency / DT))
    assert np.all(taken[updates] % round(1.0 / (rate * DT)) == 0)
    fixes = run["pos"][updates] - np.column_stack([taken[updates] * DT, np.zeros(len(updates)), np.zeros(len(updates))])
    bound = 5.0 / math.sqrt(2 * len(updates))
    assert abs(fixes[:, :2].std() / sh - 1.0) < bound
    assert abs(fixes[:, 2].std() / sv - 1.0) < bound


def test_gnss_error_is_metres_and_slowly_correlated() -> None:
    cfg = SensorConfig(position="gnss")
    sh, _, ch, _, tau, rate, _ = S.POSITION_PRESETS["gnss"]
    first = []
    later = []
    for seed in range(300):
        run = _fly(cfg, seed, 11000)
        taken = run["pos_step"]
        first.append(run["pos"][np.argmax(taken >= 0), 0])
        later.append(run["pos"][-1, 0])
    first_a, later_a = np.array(first), np.array(later)
    total = math.sqrt(sh**2 + ch**2)
    assert abs(first_a.std() / total - 1.0) < 5.0 / math.sqrt(2 * 300)
    # ~10 s apart with tau = 60 s: the correlated part keeps exp(-10/60) of its correlation
    r = np.corrcoef(first_a, later_a)[0, 1]
    expected = ch**2 * math.exp(-10.8 / tau) / total**2
    assert abs(r - expected) < 5.0 / math.sqrt(300)
    assert 0.5 <= total <= 1.0 and rate >= 5.0


def test_vehicles_sensors_are_independent_and_repeat() -> None:
    cfg = SensorConfig(position="mocap")
    a = _fly(cfg, 1, 2000)
    assert np.array_equal(a["gyro"], _fly(cfg, 1, 2000)["gyro"])
    b = _fly(cfg, 2, 2000)
    assert abs(np.corrcoef(a["gyro"][:, 0], b["gyro"][:, 0])[0, 1]) < 5.0 / math.sqrt(2000)
