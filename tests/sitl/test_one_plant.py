"""One plant: the in-process kernel and the SITL's vehicle model fly the same vehicle the same way.

A quad (taking off from the ground, so the grounded freeze of the attitude SMC is exercised) and a
rover are driven with one setpoint sequence through the SITL's ``QuadModel``/``RoverModel``
(attitude-setpoint and drive interfaces) and through the kernel's step 4
(``sitl.kernel.advance_vehicles``, as ``run_chunk`` calls it); the trajectories must agree.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.loop import (
    KIND_QUAD,
    KIND_ROVER,
    M_N,
    SP_N,
    SP_PITCH,
    SP_ROLL,
    SP_ROVER_SPEED,
    SP_ROVER_YAW_RATE,
    SP_THRUST,
    SP_YAW,
)
from autopilot.control.params import GAIN_SETS, QuadParams, ThrustLimits, UgvParams
from autopilot.control.smc import STATE_N
from sitl import kernel
from sitl.physics import ACT_N, Q_EUL, Q_N, Q_POS, R_HEADING, R_N, R_X
from sitl.vehicle_model import PHYSICS_DT, QuadModel, RoverModel

A_SCALE, B_SCALE = 2.5, 1.75
SETPOINT_EVERY = 10  # physics steps per setpoint (a 100 Hz companion)
N_SETPOINTS = 300
DIST = (0.3, -0.2, 0.05)  # constant acceleration disturbance on the quad [m/s^2]
ROVER_DIST = (0.02, -0.01, 0.0)


def setpoints(k: int) -> tuple[tuple[float, float, float], float, float, float]:
    """Quad attitude and thrust, rover speed and yaw rate of setpoint ``k``: ground, then climb and manoeuvre."""
    t = k * SETPOINT_EVERY * PHYSICS_DT
    thrust = 0.3 if t < 0.5 else 0.7 if t < 1.5 else 0.52
    euler = (0.05 * math.sin(3.0 * t), -0.04 * math.cos(2.0 * t), 0.2 * t)
    return euler, thrust, 0.8 + 0.2 * math.sin(t), 0.3 * math.cos(1.5 * t)


def fly_sitl() -> np.ndarray:
    quad = QuadModel(QuadParams(), GAIN_SETS["paper"], ThrustLimits(), (1.0, -2.0, 0.0), 0.4, 0.0, A_SCALE, B_SCALE)
    quad.configure_plant(QuadParams().mass, True)
    quad.dist[:] = DIST
    rover = RoverModel(UgvParams(), (3.0, 1.0, 0.0), -0.3, 0.0)
    rover.dist[:] = ROVER_DIST
    rows = []
    for k in range(N_SETPOINTS):
        euler, thrust, speed, yaw_rate = setpoints(k)
        quad.attitude(euler, thrust)
        rover.drive(speed, yaw_rate)
        quad.advance(SETPOINT_EVERY)
        rover.advance(SETPOINT_EVERY)
        rows.append(np.concatenate([quad.x, rover.x, quad.att_state.ravel()]))
    return np.array(rows)


def fly_kernel(gain_scale: float = 1.0) -> np.ndarray:
    n_steps = N_SETPOINTS * SETPOINT_EVERY
    airframe = QuadParams()
    kind = np.array([KIND_QUAD, KIND_ROVER], dtype=np.int64)
    kidx = np.array([0, 0], dtype=np.int64)
    sp = np.zeros((2, SP_N))
    quad_x = np.zeros((1, Q_N))
    quad_x[0, Q_POS:Q_POS + 3] = (1.0, -2.0, 0.0)
    quad_x[0, Q_EUL + 2] = 0.4
    quad_plant = airframe.model_vector(A_SCALE, B_SCALE)[None, :].copy()
    quad_nominal = airframe.model_vector()[None, :].copy()
    quad_dist = np.tile(np.array(DIST), (1, n_steps, 1))
    quad_ground = np.zeros(1)
    att_gains = GAIN_SETS["paper"].attitude.pack()[None].copy()
    att_gains[0, 0, 0] *= gain_scale
    att_state = np.zeros((1, 3, STATE_N))
    rover_x = np.zeros((1, R_N))
    rover_x[0, R_X:R_X + 2] = (3.0, 1.0)
    rover_x[0, R_HEADING] = -0.3
    rover_plant = UgvParams().pack()[None, :].copy()
    rover_dist = np.tile(np.array(ROVER_DIST), (1, n_steps, 1))
    act = np.zeros((1, ACT_N))
    work = np.zeros((5, max(Q_N, R_N)))
    scratch = np.zeros((8, M_N))
    rows = []
    for k in range(N_SETPOINTS):
        euler, thrust, speed, yaw_rate = setpoints(k)
        sp[0, SP_ROLL], sp[0, SP_PITCH], sp[0, SP_YAW], sp[0, SP_THRUST] = (*euler, thrust)
        sp[1, SP_ROVER_SPEED], sp[1, SP_ROVER_YAW_RATE] = speed, yaw_rate
        for step in range(k * SETPOINT_EVERY, (k + 1) * SETPOINT_EVERY):
            kernel.advance_vehicles(step, PHYSICS_DT, kind, kidx, sp, quad_x, quad_plant, quad_nominal, quad_dist,
                                    quad_ground, att_gains, att_state, rover_x, rover_plant, rover_dist, act, work,
                                    scratch)
        rows.append(np.concatenate([quad_x[0], rover_x[0], att_state[0].ravel()]))
    return np.array(rows)


@pytest.fixture(scope="module")
def sitl_trajectory() -> np.ndarray:
    return fly_sitl()


def test_the_scenario_leaves_the_ground_and_manoeuvres(sitl_trajectory: np.ndarray) -> None:
    down = sitl_trajectory[:, Q_POS + 2]
    assert np.all(down[:45] == 0.0)  # on the ground for the first 0.45 s (adaptation frozen)
    assert down[-1] < -1.0
    assert np.ptp(sitl_trajectory[50:, Q_EUL]) > 0.05  # roll moves


def test_kernel_and_sitl_fly_the_same_trajectory(sitl_trajectory: np.ndarray) -> None:
    np.testing.assert_allclose(fly_kernel(), sitl_trajectory, rtol=1e-9, atol=1e-12)


def test_the_comparison_sees_a_perturbed_gain(sitl_trajectory: np.ndarray) -> None:
    diff = np.max(np.abs(fly_kernel(gain_scale=1.0 + 1e-6) - sitl_trajectory))
    assert diff > 1e-9
