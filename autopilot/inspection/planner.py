"""From the ``[inspection]`` section and the vehicles to an ``InspectionPlan``.

Roles: the one quad without ``follow`` leads and flies the planned path; every other quad follows
it in a formation slot derived from ``inspection.formation`` with the row pitch as lateral spacing,
so that a pass of N quads images N adjacent rows; each rover without ``follow`` drives the trench
of the same index.  The leader's path is a lawnmower over the rows (or the waypoints of
``leader_path_file``): pass k flies along the rows, alternately forward and back, placed so that
the slots lie over the centrelines of N rows, and runs past the row ends by half a footprint, the
formation's trail and ``run_in_m``.  Errors are ``ConfigError`` naming the key.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from shapely.geometry import Polygon
from shapely.validation import explain_validity

from ..config import ConfigError
from .coverage import Camera
from .geodesy import LocalFrame
from .park import Park, build_park
from .path import KinematicLimits, PlannedPath, plan_path
from .schema import FormationShape, InspectionConfig, LatLon, NorthEast
from .waypoints import read_waypoint_file

ALONGSIDE_ITERATIONS = 4  # fixed-point steps matching a rover's trench time to the leader's


class VehicleRole(Protocol):
    """What planning reads of a vehicle (``autopilot.mission.VehicleConfig`` is one)."""

    @property
    def name(self) -> str: ...
    @property
    def type(self) -> str: ...
    @property
    def follow(self) -> str | None: ...
    @property
    def offset_m(self) -> tuple[float, float, float] | None: ...


@dataclass(frozen=True)
class Trench:
    name: str
    rover: str | None
    ne_m: np.ndarray  # (n, 2) polyline


@dataclass(frozen=True)
class InspectionPlan:
    config: InspectionConfig
    frame: LocalFrame
    park: Park
    camera: Camera
    geofence: Polygon  # (north, east)
    leader: str
    offsets: dict[str, tuple[float, float, float]]  # follower quad -> (forward, right, down) slot
    paths: dict[str, PlannedPath]  # the leader's and each trench rover's own path
    trenches: tuple[Trench, ...]
    passes: int  # 0 for a path read from leader_path_file

    @property
    def duration_s(self) -> float:
        return max(p.duration for p in self.paths.values())

    @property
    def quads(self) -> tuple[str, ...]:
        return (self.leader, *self.offsets)

    def trajectory_for(self, name: str) -> PlannedPath | None:
        return self.paths.get(name)


def formation_offsets(shape: FormationShape, followers: int, pitch_m: float) -> list[tuple[float, float, float]]:
    """(forward, right, down) slots of ``followers`` quads: one row pitch apart across the track."""
    out = []
    for k in range(followers):
        if shape.shape == "echelon":
            rank, side = k + 1, (1.0 if shape.side == "right" else -1.0)
        else:  # v and line alternate left, right
            rank, side = k // 2 + 1, (-1.0 if k % 2 == 0 else 1.0)
        forward = 0.0 if shape.shape == "line" else -rank * shape.trail_m
        out.append((forward, side * rank * pitch_m, 0.0))
    return out


def _roles(vehicles: Sequence[VehicleRole], trenches: int) -> tuple[str, list[str], list[str]]:
    """The leader, the follower quads and the trench rovers; checks the inspection-specific rules."""
    leaders = [v for v in vehicles if v.type == "quad" and v.follow is None]
    if not leaders:
        raise ConfigError("vehicles: an inspection mission needs one quad without 'follow' (the leader)")
    leader = leaders[0].name
    followers: list[str] = []
    rovers: list[str] = []
    for i, v in enumerate(vehicles):
        key = f"vehicles[{i}]"
        if v.type == "quad" and v.name != leader:
            if v.follow != leader:
                raise ConfigError(f"{key}.follow: in an inspection mission every other quad follows the leader "
                                  f"{leader!r}, got {v.follow!r}")
            if v.offset_m is not None:
                raise ConfigError(f"{key}.offset_m: derived from [inspection.formation] in an inspection mission; "
                                  "remove it")
            followers.append(v.name)
        elif v.type == "rover" and v.follow is None:
            if len(rovers) == trenches:
                raise ConfigError(f"{key}: rover {v.name!r} has no trench to drive ([[inspection.trenches]] has "
                                  f"{trenches}); add one or let it follow the leader")
            rovers.append(v.name)
    return leader, followers, rovers


def _ne_points(frame: LocalFrame, latlon: tuple[LatLon, ...], ned: tuple[NorthEast, ...], key: str,
               minimum: int) -> np.ndarray:
    if bool(latlon) == bool(ned):
        raise ConfigError(f"{key}: give exactly one of latlon or ned_m")
    points = frame.latlon_to_ne(latlon) if latlon else np.asarray(ned, dtype=float)
    name = "latlon" if latlon else "ned_m"
    if len(points) < minimum:
        raise ConfigError(f"{key}.{name}: expected at least {minimum} points, got {len(points)}")
    return points


def _geofence(cfg: InspectionConfig, frame: LocalFrame) -> Polygon:
    g = cfg.geofence
    fence = Polygon(_ne_points(frame, g.latlon, g.ned_m, "inspection.geofence", 3))
    if not fence.is_valid or fence.area <= 0.0:
        raise ConfigError(f"inspection.geofence: invalid polygon ({explain_validity(fence)})")
    return fence


def _check_side_overlap(cfg: InspectionConfig, camera: Camera, pitch: float, quads: int) -> None:
    if quads < 2:
        return
    across = float(camera.footprint(cfg.height_above_panels_m)[0])
    overlap = 1.0 - pitch / across
    if overlap + 1e-9 < cfg.camera.side_overlap:
        needed = pitch / (1.0 - cfg.camera.side_overlap)
        fix = (f"fly at least {needed / (2.0 * math.tan(0.5 * camera.fov_rad[0])):.2f} m above the panels"
               if camera.fov_rad is not None else f"widen footprint_m[0] to {needed:.2f} m")
        raise ConfigError(f"inspection.camera.side_overlap: footprints {across:.2f} m wide overlap by {overlap:.1%} at "
                          f"the row pitch {pitch:.2f} m, less than {cfg.camera.side_overlap:.0%}; {fix}")


def lawnmower(park: Park, slots_right: np.ndarray, run_past_m: float, down_m: float) -> np.ndarray:
    """NED waypoints of the leader: one pass per group of ``len(slots_right)`` rows, alternating direction.

    The last group is shifted back to end on the last row, so every row is imaged.
    """
    n = len(slots_right)
    rows = park.row_offsets()
    if len(rows) >= n:
        starts = sorted({min(i, len(rows) - n) for i in range(0, len(rows), n)})
        centres = [float(rows[i:i + n].mean()) for i in starts]
    else:
        centres = [float(rows.mean())]
    a0, a1 = park.extent(park.along)
    points = []
    for k, centre in enumerate(centres):
        direction = 1.0 if k % 2 == 0 else -1.0
        cross = centre - direction * float(slots_right.mean())
        ends = (a0 - run_past_m, a1 + run_past_m)[:: int(direction)]
        points += [along * park.along + cross * park.across for along in ends]
    return np.column_stack([np.array(points), np.full(len(points), down_m)])


def _trench_path(trench: Trench, index: int, speed: float | None, limits: KinematicLimits,
                 alongside_s: float) -> PlannedPath:
    """The rover's path along a trench, at ``speed`` or at the speed that takes ``alongside_s``."""
    key = f"inspection.trenches[{index}]"
    waypoints = np.column_stack([trench.ne_m, np.zeros(len(trench.ne_m))])
    if speed is not None:
        if speed > limits.speed_mps:
            raise ConfigError(f"{key}.speed_mps: {speed:g} m/s exceeds inspection.limits.rover_speed_mps = "
                              f"{limits.speed_mps:g}")
        return plan_path(waypoints, speed, limits, where=key)
    path = plan_path(waypoints, limits.speed_mps, limits, where=key)
    if path.duration >= alongside_s:
        raise ConfigError(f"{key}: the rover cannot stay alongside the formation: the trench takes "
                          f"{path.duration:.0f} s at inspection.limits.rover_speed_mps = {limits.speed_mps:g}, "
                          f"the leader {alongside_s:.0f} s")
    cruise = path.length_m / alongside_s
    for _ in range(ALONGSIDE_ITERATIONS):
        path = plan_path(waypoints, cruise, limits, where=key)
        cruise *= path.duration / alongside_s
    return path


def plan_inspection(cfg: InspectionConfig, vehicles: Sequence[VehicleRole], mission_dir: Path) -> InspectionPlan:
    """Plan the inspection of a mission (see the module docstring)."""
    frame = LocalFrame(cfg.origin)
    park = build_park(cfg.park, frame, mission_dir)
    if (cfg.camera.fov_deg is None) == (cfg.camera.footprint_m is None):
        raise ConfigError("inspection.camera: give exactly one of fov_deg or footprint_m")
    camera = Camera.from_config(cfg.camera)
    leader, followers, rovers = _roles(vehicles, len(cfg.trenches))
    lim = cfg.limits
    quad_limits = KinematicLimits(lim.quad_speed_mps, lim.quad_accel_mps2, lim.quad_yaw_rate_radps)
    if cfg.ground_speed_mps > lim.quad_speed_mps:
        raise ConfigError(f"inspection.ground_speed_mps: {cfg.ground_speed_mps:g} m/s exceeds "
                          f"inspection.limits.quad_speed_mps = {lim.quad_speed_mps:g}")
    _check_side_overlap(cfg, camera, park.pitch_m, 1 + len(followers))
    offsets = dict(zip(followers, formation_offsets(cfg.formation, len(followers), park.pitch_m), strict=True))
    slots = np.array([(0.0, 0.0), *[(f, r) for f, r, _ in offsets.values()]])
    if cfg.leader_path_file is not None:
        key = "inspection.leader_path_file"
        waypoints = read_waypoint_file(mission_dir / cfg.leader_path_file, frame, key)
        passes = 0
    else:
        key = "inspection.park"
        along = float(camera.footprint(cfg.height_above_panels_m)[1])
        run_past = 0.5 * along + float(-slots[:, 0].min()) + cfg.run_in_m
        waypoints = lawnmower(park, slots[:, 1], run_past, park.panel_top_down_m - cfg.height_above_panels_m)
        passes = len(waypoints) // 2
    paths = {leader: plan_path(waypoints, cfg.ground_speed_mps, quad_limits, slots, where=key)}
    rover_limits = KinematicLimits(lim.rover_speed_mps, lim.rover_accel_mps2, lim.rover_yaw_rate_radps)
    trenches = []
    for i, t in enumerate(cfg.trenches):
        trench = Trench(t.name, rovers[i] if i < len(rovers) else None,
                        _ne_points(frame, t.latlon, t.ned_m, f"inspection.trenches[{i}]", 2))
        trenches.append(trench)
        if trench.rover is not None:
            paths[trench.rover] = _trench_path(trench, i, t.speed_mps, rover_limits, paths[leader].duration)
    return InspectionPlan(config=cfg, frame=frame, park=park, camera=camera, geofence=_geofence(cfg, frame),
                          leader=leader, offsets=offsets, paths=paths, trenches=tuple(trenches),
                          passes=passes)
