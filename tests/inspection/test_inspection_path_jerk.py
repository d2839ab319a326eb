"""Planned paths bound their jerk by accel / JERK_TIME_S: small speed changes, squeezed fillets, shipped missions.

Regressions: a speed ramp used to last 1.875 dv / a, so a small dv was made almost at once (unbounded
jerk); a fillet squeezed by short legs was flown at the speed its acceleration allowed, whatever its
curvature rate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from inspection_helpers import INSPECTION_MISSIONS

from autopilot.control.trajectory import ReferenceSamples
from autopilot.inspection.checks import nominal_references
from autopilot.inspection.path import JERK_TIME_S, PLANNING_MARGIN, KinematicLimits, plan_path, slot_reference
from autopilot.mission import load_mission

LIMITS = KinematicLimits(speed_mps=5.0, accel_mps2=2.0, yaw_rate_radps=0.6)
JERK = LIMITS.accel_mps2 * PLANNING_MARGIN / JERK_TIME_S  # 1.8 m/s^3
DT = 1e-3


def _flown(points, cruise: float, slots=((0.0, 0.0),)) -> list[ReferenceSamples]:
    path = plan_path(np.array([(n, e, -6.0) for n, e in points]), cruise, LIMITS, np.array(slots))
    leader = path.evaluate(np.arange(0.0, path.duration + DT, DT))
    return [slot_reference(leader, (f, r, 0.0)) for f, r in slots]


def _max_jerk(ref: ReferenceSamples, dt: float = DT) -> float:
    return float(np.linalg.norm(np.diff(ref.acc, axis=0), axis=1).max() / dt)


def _assert_acc_is_dvel_dt(ref: ReferenceSamples, dt: float = DT) -> None:
    fd = np.diff(ref.vel, axis=0) / dt
    np.testing.assert_allclose(fd, 0.5 * (ref.acc[1:] + ref.acc[:-1]), atol=1e-3)


def test_small_speed_change_into_a_fillet_is_not_made_at_once():
    # Cruise 1 m/s, the 45 deg fillet at 0.987 m/s: the slow-down took 13 ms (372 m/s^3).
    (ref,) = _flown([(5.0, 1.0), (2.0, 0.0), (0.0, 1.0)], 1.0)
    assert _max_jerk(ref) <= JERK * 1.01
    _assert_acc_is_dvel_dt(ref)


@pytest.mark.parametrize("cruise", [1.0, 3.0, 5.0])
def test_short_straight_between_fillets_ramps_with_bounded_jerk(cruise):
    # A 0.23 m straight between fillets flown at 0.71 and 0.29 m/s: the 0.008 m/s speed-up took 8 ms.
    (ref,) = _flown([(28.0, -31.0), (-2.5, 0.0), (1.0, -12.0), (0.0, 0.0)], cruise)
    assert _max_jerk(ref) <= JERK * 1.01
    _assert_acc_is_dvel_dt(ref)


@pytest.mark.parametrize("slots", [((0.0, 0.0),), ((0.0, 0.0), (-4.0, -6.0), (-8.0, 12.0))], ids=["alone", "formation"])
@pytest.mark.parametrize("leg", [1.0, 0.2])
@pytest.mark.parametrize("turn_deg", [2.0, 4.0])
def test_fillet_squeezed_by_a_short_leg_bounds_the_jerk_of_vehicle_and_slots(turn_deg, leg, slots):
    # Two small turns around a short leg at 5 m/s: the fillets are far tighter than the preferred
    # radius; the vehicle's lateral jerk reached 42 m/s^3 on a 1 m leg, 187 on a 0.2 m one.
    d = math.radians(turn_deg)
    p2 = (40.0 + leg * math.cos(d), leg * math.sin(d))
    points = [(0.0, 0.0), (40.0, 0.0), p2, (p2[0] + 40.0 * math.cos(2 * d), p2[1] + 40.0 * math.sin(2 * d))]
    for ref in _flown(points, 5.0, slots):
        assert _max_jerk(ref) <= JERK * 1.01
        _assert_acc_is_dvel_dt(ref)
        assert np.linalg.norm(ref.acc, axis=1).max() <= LIMITS.accel_mps2


@pytest.mark.parametrize("path", INSPECTION_MISSIONS, ids=lambda p: p.stem)
def test_shipped_mission_references_keep_the_planners_jerk_bound(path):
    # solar-small's U-turns: a 1.2 m straight between fillets was ramped 0.3 m/s in 0.3 s (18 m/s^3).
    mission = load_mission(path)
    lim = mission.inspection.limits
    refs = nominal_references(mission, np.arange(0.0, mission.duration_s, 0.002))
    for v in mission.vehicles:
        accel = lim.quad_accel_mps2 if v.type == "quad" else lim.rover_accel_mps2
        jerk = _max_jerk(refs[v.name], 0.002)
        assert jerk <= accel * PLANNING_MARGIN / JERK_TIME_S * 1.01, (v.name, jerk)
