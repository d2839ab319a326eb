"""The SITL's realistic quad flies on its estimator as the kernel's does, and its telemetry is the estimate.

The setpoint sequence of ``test_realistic_sitl`` through a ``QuadModel`` built with sensors and an
estimator (as ``sitl.server`` builds one) and through ``kernel.advance_sensed_vehicles`` with the
arrays ``autopilot.inprocess`` builds: the true trajectories agree; the SITL's kinematics (what
LOCAL_POSITION_NED, ATTITUDE and ODOMETRY carry) are the estimate, not the truth, and ODOMETRY
carries the estimator's covariances.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.loop import KIND_QUAD, M_N, SP_N, SP_PITCH, SP_ROLL, SP_THRUST, SP_YAW
from autopilot.control.params import QUAD_GRAVITY, QuadParams, ThrustLimits
from autopilot.control.smc import STATE_N
from sitl import kernel, rigid_body, sensors
from sitl.config import EstimatorConfig, RealisticConfig
from sitl.estimator import E_N, E_P, NX
from sitl.estimator_io import estimator_params
from sitl.physics import ACT_N, Q_N, Q_POS, R_N
from sitl.telemetry import build_odometry
from sitl.vehicle_model import PHYSICS_DT, QuadModel
from tests.sitl.test_realistic_sitl import A_SCALE, B_SCALE, GUST, N_SETPOINTS, SEED, SETPOINT_EVERY, _gains, setpoints

CFG = RealisticConfig()


def _sensing() -> tuple[np.ndarray, np.ndarray]:
    g = float(QuadParams().model_vector()[QUAD_GRAVITY])
    return (sensors.sensor_params(CFG.sensors, sensors.sensor_seed(3, 0), PHYSICS_DT),
            estimator_params(EstimatorConfig(), CFG.sensors, PHYSICS_DT, g))


def fly_sitl() -> tuple[np.ndarray, QuadModel]:
    airframe = QuadParams()
    build = rigid_body.row_builder(airframe, CFG, GUST, SEED, PHYSICS_DT)
    quad = QuadModel(airframe, _gains(), ThrustLimits(), (1.0, -2.0, 0.0), 0.4, 0.0, A_SCALE, B_SCALE, build,
                     _sensing())
    quad.configure_plant(airframe.mass, True)
    rows = []
    for k in range(N_SETPOINTS):
        euler, thrust = setpoints(k)
        quad.attitude(euler, thrust)
        quad.advance(SETPOINT_EVERY)
        rows.append(quad.x[:Q_N].copy())
    return np.array(rows), quad


def fly_kernel() -> np.ndarray:
    airframe = QuadParams()
    n_steps = N_SETPOINTS * SETPOINT_EVERY
    kind, kidx = np.array([KIND_QUAD], dtype=np.int64), np.array([0], dtype=np.int64)
    sp = np.zeros((1, SP_N))
    quad_x = np.zeros((1, rigid_body.X_N))
    quad_x[0, Q_POS:Q_POS + 3] = (1.0, -2.0, 0.0)
    quad_x[0, 8] = 0.4
    plant = rigid_body.plant_rows(airframe.model_vector(A_SCALE, B_SCALE), airframe, "realistic", CFG, GUST, 3, 1,
                                  PHYSICS_DT)
    sens_params, est_params = (a[None].copy() for a in _sensing())
    args = (plant, airframe.model_vector()[None, :].copy(), np.zeros((1, n_steps, 3)), np.zeros(1),
            _gains().attitude.pack()[None].copy(), np.zeros((1, 3, STATE_N)), np.zeros((0, R_N)), np.zeros((0, 9)),
            np.zeros((0, n_steps, 3)), np.zeros((1, ACT_N)), np.zeros((5, max(Q_N, R_N))), np.zeros((8, M_N)),
            sens_params, np.zeros((1, sensors.SS_N)), est_params, np.zeros((1, E_N)))
    rows = []
    for k in range(N_SETPOINTS):
        euler, thrust = setpoints(k)
        sp[0, SP_ROLL], sp[0, SP_PITCH], sp[0, SP_YAW], sp[0, SP_THRUST] = (*euler, thrust)
        for step in range(k * SETPOINT_EVERY, (k + 1) * SETPOINT_EVERY):
            kernel.advance_sensed_vehicles(step, PHYSICS_DT, kind, kidx, sp, quad_x, *args)
        rows.append(quad_x[0, :Q_N].copy())
    return np.array(rows)


def test_sitl_flies_on_its_estimate_as_the_kernel_and_reports_it() -> None:
    sitl, quad = fly_sitl()
    assert sitl[-1, Q_POS + 2] < -1.0  # it took off
    np.testing.assert_allclose(fly_kernel(), sitl, rtol=1e-9, atol=1e-12)
    k = quad.kinematics()
    truth = quad.x[Q_POS:Q_POS + 3]
    error = np.array(k.position) - truth
    assert 1e-5 < np.linalg.norm(error) < 0.1  # the estimate, not the truth
    assert k.pose_covariance is not None and k.velocity_covariance is not None
    p = quad.est[E_P:E_P + NX * NX].reshape(NX, NX)
    assert math.isclose(k.pose_covariance[0], p[0, 0]) and math.isclose(k.pose_covariance[6], p[1, 1])
    assert all(math.isfinite(c) for c in k.pose_covariance + k.velocity_covariance)
    pose = np.zeros((6, 6))
    pose[np.triu_indices(6)] = k.pose_covariance
    assert np.all(np.linalg.eigvalsh(pose + np.triu(pose, 1).T) > 0.0)  # a covariance
    snapshot = type("S", (), {"time_usec": 1, "local_position": k.position, "quaternion": (1.0, 0.0, 0.0, 0.0),
                              "kinematics": k})()
    msg = build_odometry(snapshot)
    assert msg.get_type() == "ODOMETRY" and msg.pose_covariance[0] == k.pose_covariance[0]
    assert mavlink.MAVLink_odometry_message  # the message packs with the covariances
    msg.pack(mavlink.MAVLink(None))
