"""The per-vehicle models on their own: onboard control modes, ground contact, the rover, rotations."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from autopilot.control.params import GAIN_SETS, QuadParams, ThrustLimits, UgvParams
from autopilot.control.rotation import body_rates, euler_to_quaternion, ned_to_body, quaternion_to_euler
from sitl.navigator import Navigator, Phase, Speeds
from sitl.vehicle_model import CTRL_POSITION, QuadModel, RoverModel

NAN3 = (math.nan, math.nan, math.nan)
TICK_STEPS = 2


def quad(uncertain: bool = False) -> QuadModel:
    model = QuadModel(QuadParams(), GAIN_SETS["paper"], ThrustLimits(), (1.0, 2.0, -5.0), 0.3, 0.0, 2.5, 1.75)
    model.configure_plant(QuadParams().mass, uncertain)
    return model


def run(model: QuadModel | RoverModel, seconds: float) -> None:
    """Advance ``model`` by ``seconds`` in ticks of TICK_STEPS physics steps, as the server does."""
    for _ in range(round(seconds * 1000 / TICK_STEPS)):
        model.advance(TICK_STEPS)


def test_a_quad_starts_on_the_ground_and_motors_off_keep_it_there() -> None:
    model = quad()
    assert model.position_ned == (1.0, 2.0, 0.0) and model.yaw == pytest.approx(0.3)
    run(model, 0.5)
    assert model.position_ned == (1.0, 2.0, 0.0) and model.grounded and model.load_fraction == 0.0
    model.idle()
    run(model, 0.5)
    assert model.grounded and 0.0 < model.load_fraction < 0.1


@pytest.mark.parametrize("uncertain", [False, True])
def test_position_mode_takes_off_and_holds_with_and_without_uncertainty(uncertain: bool) -> None:
    model = quad(uncertain)
    model.position((1.0, 2.0, -3.0), NAN3, NAN3, 0.3)
    assert model.control == CTRL_POSITION
    run(model, 10.0)  # a raw 3 m step: PX4's default gains settle it within ~10 s
    assert model.position_ned == pytest.approx((1.0, 2.0, -3.0), abs=0.01)
    assert model.yaw == pytest.approx(0.3, abs=1e-3) and not model.grounded
    assert model.load_fraction == pytest.approx(0.5, abs=0.01)  # hover thrust


def test_velocity_and_acceleration_targets() -> None:
    model = quad()
    model.position((1.0, 2.0, -3.0), NAN3, NAN3, 0.0)
    run(model, 5.0)
    model.position(NAN3, (2.0, -1.0, 0.0), NAN3, 0.0)
    run(model, 10.0)  # PX4's velocity PI (1.8, 0.4) settles a step slowly
    assert model.kinematics().velocity == pytest.approx((2.0, -1.0, 0.0), abs=0.05)
    model.position((math.nan, math.nan, -3.0), NAN3, (0.5, 0.0, math.nan), 0.0)  # accelerate north, hold altitude
    v0 = model.kinematics().velocity[0]
    run(model, 1.0)
    assert model.kinematics().velocity[0] - v0 == pytest.approx(0.5, abs=0.1)


def test_attitude_and_body_rate_modes() -> None:
    model = quad()
    model.position((1.0, 2.0, -3.0), NAN3, NAN3, 0.0)
    run(model, 5.0)
    model.attitude((0.1, -0.1, 0.0), 0.5 / (math.cos(0.1) ** 2))
    run(model, 1.0)
    k = model.kinematics()
    assert k.euler[:2] == pytest.approx((0.1, -0.1), abs=2e-3)
    assert k.velocity[0] > 0.5 and k.velocity[1] > 0.5  # nose down: north; right roll: east
    model.body_rate((0.0, 0.0, 0.4), 0.5)
    run(model, 1.0)
    assert model.kinematics().body_rates[2] == pytest.approx(0.4, abs=0.01)


def test_a_large_position_step_is_approached_at_the_speed_limit_without_a_limit_cycle() -> None:
    model = quad()
    model.set_xy_speed_max(5.0)
    model.position((1.0, 2.0, -3.0), NAN3, NAN3, 0.0)
    run(model, 5.0)
    model.position((1.0, 22.0, -3.0), NAN3, NAN3, 0.0)
    peak = 0.0
    late = 0.0
    for i in range(150):
        run(model, 0.1)
        speed = model.kinematics().velocity[1]
        peak = max(peak, speed)
        if i >= 120:  # the last 3 s
            late = max(late, abs(speed))
    assert peak == pytest.approx(5.0, abs=1.0)  # PX4 limits the velocity setpoint to MPC_XY_VEL_MAX
    assert model.position_ned == pytest.approx((1.0, 22.0, -3.0), abs=0.1) and late < 0.05  # settled, no cycle


def test_rover_follows_its_reference_inputs() -> None:
    model = RoverModel(UgvParams(), (0.0, 0.0, 0.0), 0.0, 0.0)
    model.drive(1.0, 0.0)
    run(model, 3.0)
    assert model.kinematics().velocity[:2] == pytest.approx((1.0, 0.0), abs=0.02)
    model.drive(0.0, 0.5)
    run(model, 3.0)
    assert model.kinematics().body_rates[2] == pytest.approx(0.5, abs=0.05)
    model.stop()
    run(model, 5.0)
    assert np.allclose(model.kinematics().velocity, 0.0, atol=1e-2)


def test_navigator_takeoff_ramps_then_holds_at_the_target() -> None:
    nav = Navigator()
    nav.takeoff((0.0, 0.0, 0.0), 0.0, -2.0)
    speeds = Speeds(takeoff=1.5, land=0.7, cruise=5.0, climb=3.0)
    refs = [nav.step(0.01, (0.0, 0.0, 0.0), speeds) for _ in range(400)]
    velocities = [r.velocity[2] for r in refs]
    accelerations = [r.acceleration[2] for r in refs]
    assert -1.5 <= min(velocities) < -1.3 and velocities[0] > -0.1  # speeds up smoothly, bounded
    assert max(abs(b - a) for a, b in itertools.pairwise(accelerations)) / 0.01 < 5.0  # jerk-bounded
    assert min(r.position[2] for r in refs) >= -2.0 - 1e-9  # never past the target
    assert refs[-1].position[2] == pytest.approx(-2.0, abs=2e-3)
    nav.step(0.01, (0.0, 0.0, -2.0), speeds)
    assert nav.phase is Phase.HOLD


def test_rotations_round_trip() -> None:
    euler = (0.2, -0.3, 2.5)
    assert quaternion_to_euler(euler_to_quaternion(*euler)) == pytest.approx(euler)
    assert quaternion_to_euler((2.0, 0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)  # normalised
    with pytest.raises(ValueError):
        quaternion_to_euler((0.0, 0.0, 0.0, 0.0))
    assert body_rates((0.0, 0.0, 1.0), (0.0, 0.0, 0.7)) == pytest.approx((0.0, 0.0, 0.7))
    assert ned_to_body((0.0, 0.0, math.pi / 2), (0.0, 1.0, 0.0)) == pytest.approx((1.0, 0.0, 0.0))
