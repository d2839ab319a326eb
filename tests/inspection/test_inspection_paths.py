"""Planned paths: continuous velocity and acceleration, limits respected, slots and fillets consistent."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from inspection_helpers import INSPECTION_MISSIONS

from autopilot.control.trajectory import ReferenceSamples
from autopilot.inspection.checks import nominal_references
from autopilot.inspection.path import (
    PLANNING_MARGIN,
    KinematicLimits,
    fillet_tangent_length,
    plan_path,
    slot_reference,
)
from autopilot.inspection.planner import formation_offsets
from autopilot.inspection.schema import FormationShape
from autopilot.mission import load_mission

DT = 1e-3
LIMITS = KinematicLimits(speed_mps=5.0, accel_mps2=2.0, yaw_rate_radps=0.6)


def _samples(path, dt: float = DT) -> ReferenceSamples:
    return path.evaluate(np.arange(0.0, path.duration + dt, dt))


def assert_smooth(ref: ReferenceSamples, dt: float, jerk_bound: float, label: str) -> None:
    """Finite differences match the analytic derivatives and no sample-to-sample jump exceeds a jerk bound."""
    for name, x, dx in (("pos", ref.pos, ref.vel), ("vel", ref.vel, ref.acc)):
        fd = np.diff(x, axis=0) / dt
        mid = 0.5 * (dx[1:] + dx[:-1])
        assert np.abs(fd - mid).max() < jerk_bound * dt, f"{label}: d{name}/dt differs from its derivative"
    jumps = np.abs(np.diff(ref.acc, axis=0)).max() / dt
    assert jumps < jerk_bound, f"{label}: acceleration jumps at {jumps:.1f} m/s^3"
    yaw_fd = np.diff(ref.yaw) / dt
    assert np.abs(yaw_fd - 0.5 * (ref.yaw_rate[1:] + ref.yaw_rate[:-1])).max() < 1e-3, f"{label}: yaw rate"


def assert_within(ref: ReferenceSamples, limits: KinematicLimits, label: str) -> None:
    speed, acc = np.linalg.norm(ref.vel, axis=1), np.linalg.norm(ref.acc, axis=1)
    assert speed.max() <= limits.speed_mps * (1 + 1e-9), f"{label}: speed {speed.max():.3f}"
    assert acc.max() <= limits.accel_mps2 * (1 + 1e-9), f"{label}: acceleration {acc.max():.3f}"
    assert np.abs(ref.yaw_rate).max() <= limits.yaw_rate_radps * (1 + 1e-9), f"{label}: yaw rate"


@pytest.mark.parametrize("path", INSPECTION_MISSIONS, ids=lambda p: p.stem)
def test_mission_references_are_smooth_and_within_limits(path):
    mission = load_mission(path)
    lim = mission.inspection.limits
    t = np.arange(0.0, mission.duration_s, 0.002)
    refs = nominal_references(mission, t)
    for v in mission.vehicles:
        limits = (KinematicLimits(lim.quad_speed_mps, lim.quad_accel_mps2, lim.quad_yaw_rate_radps) if v.type == "quad"
                  else KinematicLimits(lim.rover_speed_mps, lim.rover_accel_mps2, lim.rover_yaw_rate_radps))
        assert_smooth(refs[v.name], 0.002, jerk_bound=20.0, label=f"{path.stem}/{v.name}")
        assert_within(refs[v.name], limits, f"{path.stem}/{v.name}")


def test_path_starts_and_ends_at_rest_on_its_waypoints():
    wp = np.array([[0.0, 0.0, -5.0], [40.0, 0.0, -5.0], [40.0, 20.0, -8.0], [0.0, 30.0, -8.0]])
    path = plan_path(wp, 3.0, LIMITS)
    ref = path.evaluate(np.array([0.0, path.duration, path.duration + 10.0]))
    np.testing.assert_allclose(ref.pos[0], wp[0], atol=1e-9)
    np.testing.assert_allclose(ref.pos[1:], [wp[-1], wp[-1]], atol=1e-6)
    np.testing.assert_allclose(ref.vel, 0.0, atol=1e-9)
    np.testing.assert_allclose(ref.acc, 0.0, atol=1e-9)
    assert ref.yaw[0] == pytest.approx(0.0) and ref.yaw[-1] == pytest.approx(math.atan2(10.0, -40.0))


def test_cruise_speed_along_straights():
    path = plan_path(np.array([[0.0, 0.0, -5.0], [100.0, 0.0, -5.0]]), 3.0, LIMITS)
    ref = _samples(path, 0.01)
    assert np.linalg.norm(ref.vel, axis=1).max() == pytest.approx(3.0)
    assert np.linalg.norm(ref.acc, axis=1).max() == pytest.approx(LIMITS.accel_mps2 * PLANNING_MARGIN, rel=1e-3)


def test_fillet_tangent_length_of_right_angle():
    # Quarter clothoids and a half arc: between a pure arc (1) and a pure clothoid pair.
    assert 1.0 < fillet_tangent_length(math.pi / 2) < 1.6
    assert fillet_tangent_length(math.radians(10)) < fillet_tangent_length(math.radians(90))


def test_corner_passes_near_its_vertex():
    wp = np.array([[0.0, 0.0, -5.0], [50.0, 0.0, -5.0], [50.0, 50.0, -5.0]])
    path = plan_path(wp, 3.0, LIMITS)
    ne = _samples(path, 0.01).pos[:, :2]
    gap = np.hypot(*(ne - wp[1, :2]).T).min()
    assert 0.0 < gap < 3.0


def test_slot_reference_derivatives():
    wp = np.array([[0.0, 0.0, -5.0], [30.0, 0.0, -5.0], [30.0, 18.0, -5.0], [0.0, 18.0, -5.0]])
    slots = np.array([(0.0, 0.0), (-4.0, -6.0), (-8.0, 12.0)])
    path = plan_path(wp, 3.0, LIMITS, slots)
    leader = _samples(path)
    for forward, right in slots[1:]:
        ref = slot_reference(leader, (forward, right, 1.0))
        assert_smooth(ref, DT, jerk_bound=20.0, label=f"slot {forward, right}")
        assert_within(ref, LIMITS, f"slot {forward, right}")
        rel = ref.pos[:, :2] - leader.pos[:, :2]
        np.testing.assert_allclose(np.hypot(*rel.T), math.hypot(forward, right), rtol=1e-9)
        np.testing.assert_allclose(ref.pos[:, 2] - leader.pos[:, 2], 1.0)


# Examples that once failed (a small speed change made almost at once: unbounded jerk).  Pinned because
# hypothesis also draws floats from the constants of the modules loaded so far, so which examples a
# derandomized run generates depends on the tests that ran before this one.
@example([(5.0, 1.0), (2.0, 0.0), (0.0, 1.0)], 1.0)
@example([(28.0, -31.0), (-2.5, 0.0), (1.0, -12.0), (0.0, 0.0)], 1.0)
@example([(28.0, -31.0), (-2.5, 0.0), (1.0, -12.0), (0.0, 0.0)], 2.0)
@example([(28.0, -31.0), (-2.5, 0.0), (1.0, -12.0), (0.0, 0.0)], 3.0)
@example([(28.0, -31.0), (-2.5, 0.0), (1.0, -12.0), (0.0, 0.0)], 4.0)
@example([(28.0, -31.0), (-2.5, 0.0), (1.0, -12.0), (0.0, 0.0)], 5.0)
@example(
    [
        (-11.557271284359508, -20.81166766951217),
        (-0.99999, 0.9886312979495244),
        (-47.98649011125329, 42.67280719339885),
    ],
    4.856414678549609,
)
@example(
    [
        (6.103515625e-05, 3.330702850502991e-226),
        (-19.813362666161694, 3.330702850502991e-226),
        (0.0, 56.376637797987385),
    ],
    2.8034952337991754,
)
@example(
    [
        (-16.318355452298498, 10.0267606002068),
        (16.037917053797813, 59.84761044109099),
        (59.84761044109099, 54.025306279398905),
        (-16.318355452298498, 10.0267606002068),
    ],
    3.340056253840437,
)
@settings(max_examples=25)
@given(st.lists(st.tuples(st.floats(-60, 60), st.floats(-60, 60)), min_size=2, max_size=6),
       st.floats(0.5, 5.0))
def test_random_polylines_are_smooth_and_within_limits(points, cruise):
    wp = np.array([(n, e, -6.0) for n, e in points])
    legs = np.hypot(*np.diff(wp[:, :2], axis=0).T)
    headings = np.arctan2(*np.diff(wp[:, :2], axis=0).T[::-1])
    turns = np.abs((np.diff(headings) + math.pi) % (2 * math.pi) - math.pi)
    if legs.min() < 1.0 or (turns.size and turns.max() > math.radians(170)):
        return  # rejected by plan_path, tested elsewhere
    path = plan_path(wp, cruise, LIMITS)
    ref = _samples(path, 0.002)
    assert_smooth(ref, 0.002, jerk_bound=60.0, label=str(points))
    assert_within(ref, LIMITS, str(points))
    np.testing.assert_allclose(ref.pos[-1], wp[-1], atol=1e-6)


def test_degenerate_polylines_are_refused():
    from autopilot.config import ConfigError

    with pytest.raises(ConfigError, match=r"where: waypoints 1 and 2 are 0\.000 m apart"):
        plan_path(np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 0.0, 0.0]]), 2.0, LIMITS, where="where")
    with pytest.raises(ConfigError, match="waypoint 1: the path turns by 180 deg"):
        plan_path(np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), 2.0, LIMITS)
    with pytest.raises(ConfigError, match="expected at least 2 waypoints"):
        plan_path(np.array([[0.0, 0.0, 0.0]]), 2.0, LIMITS)


@pytest.mark.parametrize("shape, expected", [
    ("v", [(-4.0, -6.0, 0.0), (-4.0, 6.0, 0.0), (-8.0, -12.0, 0.0)]),
    ("echelon", [(-4.0, 6.0, 0.0), (-8.0, 12.0, 0.0), (-12.0, 18.0, 0.0)]),
    ("line", [(0.0, -6.0, 0.0), (0.0, 6.0, 0.0), (0.0, -12.0, 0.0)]),
])
def test_formation_offsets_space_slots_by_the_pitch(shape, expected):
    assert formation_offsets(FormationShape(shape=shape, trail_m=4.0), 3, 6.0) == expected
