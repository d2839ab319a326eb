"""The estimator's rows from a mission's config, and its covariance as MAVLink ODOMETRY carries it.

``estimator_params`` / ``estimator_arrays`` build what ``sitl.estimator`` runs on (``autopilot.inprocess``
and ``sitl.server`` call them); ``odometry_covariances`` reads a running estimator's covariance out
for the SITL's telemetry (``sitl.vehicle_model.QuadModel.kinematics``).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.params import QUAD_GRAVITY

from .config import EstimatorConfig, SensorConfig
from .estimator import (
    E_N,
    E_P,
    E_QUAT,
    EP_COV_EVERY,
    EP_DELAYED,
    EP_DT,
    EP_GATE,
    EP_GRAVITY,
    EP_N,
    EP_ON,
    EP_OUT_DECAY,
    EP_P0,
    EP_P0_BA,
    EP_P0_BG,
    EP_Q_ACC,
    EP_Q_BA,
    EP_Q_BG,
    EP_Q_GYRO,
    EP_R_BARO,
    EP_R_HEADING,
    EP_R_POS_H,
    EP_R_POS_V,
    EP_RESET_AFTER,
    NX,
    RING_N,
    estimate_view,
)
from .physics import Q_EUL
from .quaternion import quat_to_rotation
from .sensors import POSITION_PRESETS


def estimator_params(cfg: EstimatorConfig, sensors: SensorConfig, dt: float, gravity: float) -> np.ndarray:
    """The (EP_N,) parameter row: the sensors' noise model, the filter's choices (EP_ON 0: disabled)."""
    sh, sv, ch, cv, _tau, rate, latency = POSITION_PRESETS[sensors.position]
    latency = latency if sensors.position_latency_s is None else sensors.position_latency_s
    if round(latency / dt) >= RING_N:
        raise ValueError(f"position latency {latency} s exceeds the estimator's ring of {RING_N} steps")
    out = np.zeros(EP_N)
    out[EP_ON] = 1.0 if cfg.enabled else 0.0
    out[EP_DT] = dt
    out[EP_COV_EVERY] = max(1, round(1.0 / (cfg.covariance_rate_hz * dt)))
    out[EP_Q_ACC] = sensors.accel_noise_density**2
    out[EP_Q_GYRO] = sensors.gyro_noise_density**2
    out[EP_Q_BA] = sensors.accel_bias_walk**2
    out[EP_Q_BG] = sensors.gyro_bias_walk**2
    out[EP_R_POS_H] = sh * sh + ch * ch
    out[EP_R_POS_V] = sv * sv + cv * cv
    out[EP_R_BARO] = sensors.baro_noise_m**2
    out[EP_R_HEADING] = max(sensors.heading_noise_rad, 1e-4) ** 2
    out[EP_GATE] = cfg.gate_sigma
    out[EP_RESET_AFTER] = max(1, round(cfg.reset_after_s * rate))
    out[EP_DELAYED] = 1.0 if cfg.delayed_fusion else 0.0
    out[EP_P0 : EP_P0 + 5] = (
        max(out[EP_R_POS_H], 1e-8),
        max(out[EP_R_POS_V], 1e-8),
        cfg.init_velocity_sigma_mps**2,
        cfg.init_tilt_sigma_rad**2,
        cfg.init_yaw_sigma_rad**2,
    )
    out[EP_P0_BA] = cfg.init_accel_bias_sigma**2
    out[EP_P0_BG] = cfg.init_gyro_bias_sigma**2
    out[EP_GRAVITY] = gravity
    tau = cfg.output_time_constant_s
    out[EP_OUT_DECAY] = math.exp(-dt / tau) if tau > 0.0 else 0.0
    return out


def estimator_arrays(n_quads: int, cfg: EstimatorConfig | None, sensors: SensorConfig, dt: float,
                     nominal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n_quads, EP_N) parameter rows and (n_quads, E_N) zeroed states; ``cfg`` None: all disabled."""
    params = np.zeros((n_quads, EP_N))
    if cfg is not None:
        for q in range(n_quads):
            params[q] = estimator_params(cfg, sensors, dt, float(nominal[QUAD_GRAVITY]))
    return params, np.zeros((n_quads, E_N))


def odometry_covariances(est: np.ndarray, gyro_variance: float) -> tuple[list[float], list[float]]:
    """MAVLink ODOMETRY's ``pose_covariance`` and ``velocity_covariance``: upper right triangles, row-major, of
    the 6x6 covariances of (x, y, z, roll, pitch, yaw) in the local NED frame and of (vx, vy, vz, rollspeed,
    pitchspeed, yawspeed) in the body FRD frame (the message's child frame).

    The attitude error is NED-frame (``R_true = (I + [dth]x) R``); Euler increments are ``W(eta) R^T dth`` with
    ``W`` the body-rate-to-Euler-rate matrix.  Rates: a gyro sample's variance plus the gyro bias's.
    """
    p = est[E_P:E_P + NX * NX].reshape(NX, NX)
    r = np.zeros((3, 3))
    quat_to_rotation(est[E_QUAT:E_QUAT + 4], r)
    view = np.zeros(12)
    estimate_view(est, view)
    roll, pitch = view[Q_EUL], view[Q_EUL + 1]
    sr, cr, tp, cp = math.sin(roll), math.cos(roll), math.tan(pitch), max(math.cos(pitch), 1e-6)
    w = np.array([[1.0, sr * tp, cr * tp], [0.0, cr, -sr], [0.0, sr / cp, cr / cp]])
    j = np.zeros((6, 9))
    j[0:3, 0:3] = np.eye(3)
    j[3:6, 6:9] = w @ r.T
    pose = j @ p[:9, :9] @ j.T
    vel = np.zeros((6, 6))
    vel[0:3, 0:3] = r.T @ p[3:6, 3:6] @ r
    vel[3:6, 3:6] = p[12:15, 12:15] + gyro_variance * np.eye(3)
    iu = np.triu_indices(6)
    return pose[iu].tolist(), vel[iu].tolist()
