"""The realistic profile in the SITL: its QuadModel flies the kernel's realistic step, turbulence included.

One setpoint sequence (ground, take-off, manoeuvre) through the SITL's ``QuadModel`` built as
``sitl.server`` builds a realistic quad, and through the kernel's step 4 with the row and state
``autopilot.inprocess`` builds: the trajectories must agree, and differ from the paper plant's.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from autopilot.control.loop import KIND_QUAD, M_N, SP_N, SP_PITCH, SP_ROLL, SP_THRUST, SP_YAW
from autopilot.control.params import GAIN_SETS, AttitudeGains, GainSet, QuadParams, ThrustLimits
from autopilot.control.smc import STATE_N
from sitl import kernel, rigid_body
from sitl.config import GustConfig, RealisticConfig
from sitl.physics import ACT_N, Q_EUL, Q_N, Q_POS, R_N
from sitl.vehicle_model import PHYSICS_DT, QuadModel

A_SCALE, B_SCALE = 2.5, 1.75
SETPOINT_EVERY = 10
N_SETPOINTS = 300
GUST = GustConfig(sigma_mps=1.0)
SEED = rigid_body.vehicle_seed(3, 0)


def _gains() -> GainSet:
    tuned = GAIN_SETS["tuned"]
    tilt = dataclasses.replace(
        tuned.attitude.roll, k_e=12.0, k_term=6.0, guard=0.39, kd_sqrt=3.0, kd_int=1.0, kd_lin=25.0
    )
    return dataclasses.replace(tuned, attitude=AttitudeGains(roll=tilt, pitch=tilt, yaw=tuned.attitude.yaw))


def setpoints(k: int) -> tuple[tuple[float, float, float], float]:
    t = k * SETPOINT_EVERY * PHYSICS_DT
    thrust = 0.3 if t < 0.5 else 0.7 if t < 1.5 else 0.52
    return (0.05 * math.sin(3.0 * t), -0.04 * math.cos(2.0 * t), 0.2 * t), thrust


def fly_sitl() -> np.ndarray:
    airframe = QuadParams()
    build = rigid_body.row_builder(airframe, RealisticConfig(), GUST, SEED, PHYSICS_DT)
    quad = QuadModel(airframe, _gains(), ThrustLimits(), (1.0, -2.0, 0.0), 0.4, 0.0, A_SCALE, B_SCALE, build)
    quad.configure_plant(airframe.mass, True)
    rows = []
    for k in range(N_SETPOINTS):
        euler, thrust = setpoints(k)
        quad.attitude(euler, thrust)
        quad.advance(SETPOINT_EVERY)
        rows.append(quad.x[:Q_N].copy())
    return np.array(rows)


def fly_kernel(profile: str) -> np.ndarray:
    airframe = QuadParams()
    n_steps = N_SETPOINTS * SETPOINT_EVERY
    kind = np.array([KIND_QUAD], dtype=np.int64)
    kidx = np.array([0], dtype=np.int64)
    sp = np.zeros((1, SP_N))
    quad_x = np.zeros((1, rigid_body.state_n(profile)))
    quad_x[0, Q_POS : Q_POS + 3] = (1.0, -2.0, 0.0)
    quad_x[0, Q_EUL + 2] = 0.4
    quad_plant = rigid_body.plant_rows(
        airframe.model_vector(A_SCALE, B_SCALE), airframe, profile, RealisticConfig(), GUST, 3, 1, PHYSICS_DT
    )
    att_gains = _gains().attitude.pack()[None].copy()
    args = (
        quad_plant,
        airframe.model_vector()[None, :].copy(),
        np.zeros((1, n_steps, 3)),
        np.zeros(1),
        att_gains,
        np.zeros((1, 3, STATE_N)),
        np.zeros((0, R_N)),
        np.zeros((0, 9)),
        np.zeros((0, n_steps, 3)),
        np.zeros((1, ACT_N)),
        np.zeros((5, max(Q_N, R_N))),
        np.zeros((8, M_N)),
    )
    rows = []
    for k in range(N_SETPOINTS):
        euler, thrust = setpoints(k)
        sp[0, SP_ROLL], sp[0, SP_PITCH], sp[0, SP_YAW], sp[0, SP_THRUST] = (*euler, thrust)
        for step in range(k * SETPOINT_EVERY, (k + 1) * SETPOINT_EVERY):
            kernel.advance_vehicles(step, PHYSICS_DT, kind, kidx, sp, quad_x, *args)
        rows.append(quad_x[0, :Q_N].copy())
    return np.array(rows)


def test_sitl_and_kernel_fly_the_same_realistic_trajectory() -> None:
    sitl = fly_sitl()
    assert sitl[-1, Q_POS + 2] < -1.0  # it took off
    np.testing.assert_allclose(fly_kernel("realistic"), sitl, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(fly_kernel("paper") - sitl)) > 1e-3  # the realistic plant is another plant
