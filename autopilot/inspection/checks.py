"""`formation mission check`: the plan's references sampled over the whole mission and checked.

Every vehicle's nominal reference is sampled every ``SAMPLE_DT_S``: a vehicle with its own
trajectory evaluates it, a follower sits in its slot (its leader's pose plus the rotated offset),
a rover on the ground.  Checked: the separation of every pair; for an inspection mission also the
airframe against ``inspection.limits``, each reference's speed, acceleration and yaw rate against
them, the geofence and its ceiling, the quads' clearance above the panel tops and the coverage the
planned footprints achieve.  A failure raises ``MissionError`` naming the file, key and vehicle.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import shapely

from ..control.trajectory import ReferenceSamples, WaypointPath
from ..mission import Mission, MissionError
from .coverage import CoverageReport, track_coverage
from .path import slot_reference
from .schema import InspectionConfig

SAMPLE_DT_S = 0.05
DEFAULT_MIN_SEPARATION_M = 1.0  # for missions without an [inspection] section
TOLERANCE = 1e-6  # relative slack on limits (sampling round-off)


@dataclass(frozen=True)
class PlanSummary:
    name: str
    duration_s: float
    distance_m: dict[str, float]  # planned horizontal distance per vehicle
    min_separation: tuple[float, str, str, float]  # metres, vehicles, time
    passes: int | None = None
    rows: int | None = None
    rows_covered: int | None = None  # rows imaged to at least min_coverage
    coverage: CoverageReport | None = None
    warnings: tuple[str, ...] = ()  # printed as `warning:` lines; the check still passes (exit 0)
    segments: tuple[tuple[str, int, float, float], ...] = ()  # waypoint paths: vehicle, segment, m, s


def nominal_references(mission: Mission, t: np.ndarray) -> dict[str, ReferenceSamples]:
    """Every vehicle's planned reference at times ``t`` (followers in their nominal slots)."""
    refs: dict[str, ReferenceSamples] = {}
    for v in mission.ordered_vehicles():
        trajectory = mission.trajectory_for(v)
        ref = trajectory.evaluate(t) if trajectory is not None else slot_reference(refs[v.slot()[0]], v.slot()[1])
        if v.type == "rover":
            pos, vel, acc = ref.pos.copy(), ref.vel.copy(), ref.acc.copy()
            pos[:, 2], vel[:, 2], acc[:, 2] = mission.plant.ground_down_m, 0.0, 0.0
            ref = ReferenceSamples(t=ref.t, pos=pos, vel=vel, acc=acc, yaw=ref.yaw, yaw_rate=ref.yaw_rate,
                                   yaw_acc=ref.yaw_acc)
        refs[v.name] = ref
    return refs


def _fail(mission: Mission, message: str) -> MissionError:
    return MissionError(f"{mission.source}: {message}")


def _min_separation(mission: Mission, refs: dict[str, ReferenceSamples], minimum: float, key: str):
    best = (math.inf, "", "", 0.0)
    for a, b in itertools.combinations(refs, 2):
        d = np.linalg.norm(refs[a].pos - refs[b].pos, axis=1)
        i = int(np.argmin(d))
        if d[i] < best[0]:
            best = (float(d[i]), a, b, float(refs[a].t[i]))
    if best[0] < minimum:
        raise _fail(mission, f"{key}: {best[1]} and {best[2]} come within {best[0]:.2f} m of each other at "
                             f"t = {best[3]:.1f} s (minimum {minimum:g} m)")
    return best


def airframe_accel_mps2(mission: Mission) -> float:
    """The horizontal acceleration a quad can hold in level flight within its tilt and thrust limits."""
    g = mission.airframe.gravity
    thrust_max = mission.limits.thrust_max_normalized * mission.airframe.thrust_to_weight * g
    return min(g * math.tan(mission.limits.tilt_max), math.sqrt(max(thrust_max**2 - g * g, 0.0)))


def waypoint_paths(mission: Mission) -> dict[str, WaypointPath]:
    """The vehicles that fly a waypoint path of their own (a non-inspection mission's leaders)."""
    if mission.inspection is not None:
        return {}
    paths = {v.name: mission.trajectory_for(v) for v in mission.vehicles}
    return {name: p for name, p in paths.items() if isinstance(p, WaypointPath)}


def segment_timing(paths: dict[str, WaypointPath]) -> tuple[tuple[str, int, float, float], ...]:
    """Each waypoint segment's length (m) and time (s): length x 1.875 / speed_mps (the speed is the peak)."""
    rows = []
    for name, path in paths.items():
        lengths = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
        rows += [(name, k + 1, float(lengths[k]), float(dt)) for k, dt in enumerate(np.diff(path.times))]
    return tuple(rows)


def plan_warnings(mission: Mission, refs: dict[str, ReferenceSamples]) -> tuple[str, ...]:
    """What flies, but probably not as meant: a path cut short by duration_s, a reference beyond the airframe."""
    out = [f"duration_s: {mission.duration_s:g} s ends before {name}'s waypoint path ({path.duration:.1f} s); "
           f"the rest of the path is not flown"
           for name, path in waypoint_paths(mission).items() if mission.duration_s < path.duration - TOLERANCE]
    capability = airframe_accel_mps2(mission)
    g = mission.airframe.gravity
    climb = mission.limits.thrust_max_normalized * mission.airframe.thrust_to_weight * g - g
    for v in mission.vehicles:
        if v.type != "quad":
            continue
        ref = refs[v.name]
        horizontal = np.hypot(ref.acc[:, 0], ref.acc[:, 1])
        up = -ref.acc[:, 2]
        for what, values, limit, source in (
            ("horizontal acceleration", horizontal, capability, "[limits] tilt_max and thrust"),
            ("upward acceleration", up, climb, "[limits] thrust_max_normalized x [airframe] thrust_to_weight"),
        ):
            i = int(np.argmax(values))
            if values[i] > limit * (1.0 + TOLERANCE):
                out.append(f"{v.name}: planned {what} reaches {values[i]:.2f} m/s^2 at t = {ref.t[i]:.1f} s, more "
                           f"than the {limit:.2f} m/s^2 the airframe can hold ({source}); slow the path down")
    return tuple(out)


def _check_vehicle_limits(mission: Mission, cfg: InspectionConfig) -> None:
    lim = cfg.limits
    capability = airframe_accel_mps2(mission)
    if lim.quad_accel_mps2 > capability:
        raise _fail(mission, f"inspection.limits.quad_accel_mps2: {lim.quad_accel_mps2:g} m/s^2 exceeds the "
                             f"{capability:.2f} m/s^2 the airframe can hold within [limits] tilt and thrust")
    for key, value, bound, bound_key in (
        ("rover_speed_mps", lim.rover_speed_mps, mission.ugv.speed_max, "ugv.speed_max"),
        ("rover_yaw_rate_radps", lim.rover_yaw_rate_radps, mission.ugv.yaw_rate_max, "ugv.yaw_rate_max"),
    ):
        if value > bound:
            raise _fail(mission, f"inspection.limits.{key}: {value:g} exceeds {bound_key} = {bound:g}")


def _check_reference_limits(mission: Mission, cfg: InspectionConfig, refs: dict[str, ReferenceSamples]) -> None:
    lim = cfg.limits
    for v in mission.vehicles:
        ref = refs[v.name]
        magnitudes = {"speed_mps": ("speed", "m/s", np.linalg.norm(ref.vel, axis=1)),
                      "accel_mps2": ("acceleration", "m/s^2", np.linalg.norm(ref.acc, axis=1)),
                      "yaw_rate_radps": ("yaw rate", "rad/s", np.abs(ref.yaw_rate))}
        for suffix, (what, unit, values) in magnitudes.items():
            key = f"{v.type}_{suffix}"
            limit = getattr(lim, key)
            i = int(np.argmax(values))
            if values[i] > limit * (1.0 + TOLERANCE):
                raise _fail(mission, f"inspection.limits.{key}: {v.name}'s planned {what} reaches {values[i]:.2f} "
                                     f"{unit} at t = {ref.t[i]:.1f} s (limit {limit:g})")


def _check_geofence(mission: Mission, cfg: InspectionConfig, refs: dict[str, ReferenceSamples]) -> None:
    plan = mission.inspection_plan
    ceiling = cfg.geofence.max_altitude_m
    for name, ref in refs.items():
        outside = ~shapely.contains_xy(plan.geofence, ref.pos[:, 0], ref.pos[:, 1])
        if outside.any():
            i = int(np.argmax(outside))
            raise _fail(mission, f"inspection.geofence: {name}'s planned path leaves the fence at t = {ref.t[i]:.1f} s "
                                 f"(north {ref.pos[i, 0]:.1f}, east {ref.pos[i, 1]:.1f} m)")
        altitude = -ref.pos[:, 2]
        i = int(np.argmax(altitude))
        if altitude[i] > ceiling:
            raise _fail(mission, f"inspection.geofence.max_altitude_m: {name}'s planned altitude reaches "
                                 f"{altitude[i]:.1f} m at t = {ref.t[i]:.1f} s (ceiling {ceiling:g} m)")


def _check_clearance(mission: Mission, cfg: InspectionConfig, refs: dict[str, ReferenceSamples]) -> None:
    plan = mission.inspection_plan
    key = "inspection.leader_path_file" if cfg.leader_path_file else "inspection.height_above_panels_m"
    for name in plan.quads:
        height = plan.park.panel_top_down_m - refs[name].pos[:, 2]
        i = int(np.argmin(height))
        if height[i] < cfg.min_clearance_m:
            raise _fail(mission, f"{key}: {name} flies {height[i]:.2f} m above the panel tops at "
                                 f"t = {refs[name].t[i]:.1f} s (inspection.min_clearance_m = {cfg.min_clearance_m:g})")


def planned_coverage(mission: Mission, refs: dict[str, ReferenceSamples]) -> CoverageReport:
    """Coverage of the footprints along the quads' planned references."""
    plan = mission.inspection_plan
    return track_coverage(plan.park, plan.camera, [(refs[q].t, refs[q].pos, refs[q].yaw) for q in plan.quads])


def check_mission(mission: Mission) -> PlanSummary:
    """Check the mission's plan (see the module docstring); raises ``MissionError``."""
    t = np.arange(0.0, mission.duration_s + 0.5 * SAMPLE_DT_S, SAMPLE_DT_S)
    refs = nominal_references(mission, t)
    distance = {name: float(np.hypot(*np.diff(r.pos[:, :2], axis=0).T).sum()) for name, r in refs.items()}
    cfg = mission.inspection
    if cfg is None:
        separation = _min_separation(mission, refs, DEFAULT_MIN_SEPARATION_M, "vehicles")
        return PlanSummary(mission.name, mission.duration_s, distance, separation,
                           warnings=plan_warnings(mission, refs), segments=segment_timing(waypoint_paths(mission)))
    plan = mission.inspection_plan
    if mission.duration_s < plan.duration_s:
        raise _fail(mission, f"duration_s: {mission.duration_s:g} s ends before the plan ({plan.duration_s:.1f} s); "
                             "omit duration_s to fly the whole plan")
    _check_vehicle_limits(mission, cfg)
    _check_reference_limits(mission, cfg, refs)
    separation = _min_separation(mission, refs, cfg.min_separation_m, "inspection.min_separation_m")
    _check_geofence(mission, cfg, refs)
    _check_clearance(mission, cfg, refs)
    report = planned_coverage(mission, refs)
    if report.fraction < cfg.min_coverage:
        worst = int(np.argmin(report.per_row))
        raise _fail(mission, f"inspection.min_coverage: the planned footprints image {report.fraction:.1%} of the "
                             f"panels (row {worst + 1}: {report.per_row[worst]:.1%}), less than {cfg.min_coverage:.0%}")
    return PlanSummary(mission.name, mission.duration_s, distance, separation, passes=plan.passes,
                       rows=len(plan.park.rows), rows_covered=sum(f >= cfg.min_coverage for f in report.per_row),
                       coverage=report, warnings=plan_warnings(mission, refs))
