"""`formation mission plan` outputs: per vehicle a QGroundControl ``.plan`` and a WPL 110
``.waypoints`` file, and the plan as GeoJSON.

The missions (autopilot.inspection.mission_items) fly the waypoints their paths were planned
through for the leader and the rovers (so importing the leader's as ``leader_path_file`` plans the
same path); a follower's fly its slot at the start of every geometric piece of the leader's path
(pass ends and the clothoid/arc joints of the turns).  Altitudes are relative to each vehicle's
planned home, its start point on the ground.  GeoJSON polygons follow RFC 7946 section 3.1.6:
exterior rings counter-clockwise, holes clockwise (shapely's ``orient``), in lon/lat.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from ..control.trajectory import ReferenceSamples
from ..mission import Mission
from .checks import nominal_references
from .mission_files import plan_document, write_wpl
from .mission_items import (
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_TYPE_GROUND_ROVER,
    MAV_TYPE_QUADROTOR,
    Firmware,
    MissionEnd,
    vehicle_items,
)
from .planner import InspectionPlan

GEOJSON_PATH_STEP_S = 0.5


def vehicle_waypoints(mission: Mission, name: str) -> tuple[np.ndarray, np.ndarray]:
    """NED (n, 3) waypoints and headings (rad) of a vehicle's ``.plan``."""
    plan = mission.inspection_plan
    own = plan.trajectory_for(name)
    if own is not None:  # heading of the leg each waypoint starts (the last: of the leg it ends)
        legs = np.diff(own.waypoints[:, :2], axis=0)
        headings = np.arctan2(legs[:, 1], legs[:, 0])
        return own.waypoints, np.append(headings, headings[-1])
    leader = plan.paths[plan.leader]
    ref = nominal_references(mission, np.unique(leader.piece_times()))[name]
    return ref.pos, ref.yaw


def _fence_latlon(plan: InspectionPlan) -> np.ndarray:
    ring = np.asarray(plan.geofence.exterior.coords)[:-1]
    return plan.frame.to_geodetic(np.column_stack([ring, np.zeros(len(ring))]))[:, :2]


def _cruise_mps(mission: Mission, name: str, quad: bool) -> float:
    """The speed a vehicle's mission asks for: its own path's top speed, a follower the leader's cruise."""
    own = mission.inspection_plan.trajectory_for(name)
    if own is None or quad:
        return float(mission.inspection_plan.config.ground_speed_mps)
    return float(np.max(np.r_[own.phase_v0, own.phase_v0 + own.phase_dv]))


def write_plan_files(
    mission: Mission, out_dir: Path, firmware: Firmware = "px4", end: MissionEnd = "rtl"
) -> list[Path]:
    """``<vehicle>.plan`` and ``<vehicle>.waypoints`` for every vehicle; returns the files written."""
    plan = mission.inspection_plan
    cfg = plan.config
    fence = _fence_latlon(plan)
    written = []
    for v in mission.vehicles:
        ned, yaw = vehicle_waypoints(mission, v.name)
        geodetic = plan.frame.to_geodetic(ned)
        start = plan.frame.to_geodetic(np.array([[ned[0, 0], ned[0, 1], 0.0]]))[0]
        home = (float(start[0]), float(start[1]), float(cfg.origin.alt_m))
        relative = np.column_stack([geodetic[:, :2], geodetic[:, 2] - cfg.origin.alt_m])
        quad = v.type == "quad"
        speed = _cruise_mps(mission, v.name, quad)
        items = vehicle_items(relative, np.degrees(yaw), home[:2], quad, speed, firmware, end)
        doc = plan_document(items, home, firmware, MAV_TYPE_QUADROTOR if quad else MAV_TYPE_GROUND_ROVER, speed, fence)
        path = out_dir / f"{v.name}.plan"
        path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        wpl = out_dir / f"{v.name}.waypoints"
        write_wpl(wpl, items, home)
        written += [path, wpl]
    return written


def _lonlat(plan: InspectionPlan, ne: np.ndarray) -> list[list[float]]:
    ll = plan.frame.to_geodetic(np.column_stack([ne, np.zeros(len(ne))]))
    return [[float(lon), float(lat)] for lat, lon, _ in ll]


def _polygon_geometry(plan: InspectionPlan, polygon: Polygon) -> dict:
    """A GeoJSON Polygon of a (north, east) polygon, exterior counter-clockwise and holes clockwise."""
    lonlat = Polygon(
        _lonlat(plan, np.asarray(polygon.exterior.coords)),
        [_lonlat(plan, np.asarray(ring.coords)) for ring in polygon.interiors],
    )
    oriented = orient(lonlat, sign=1.0)
    rings = [oriented.exterior, *oriented.interiors]
    return {"type": "Polygon", "coordinates": [[[float(x), float(y)] for x, y in ring.coords] for ring in rings]}


def plan_geojson(mission: Mission, refs: dict[str, ReferenceSamples]) -> dict:
    """The park, trenches, geofence and every vehicle's planned path as a GeoJSON FeatureCollection."""
    plan = mission.inspection_plan
    features = []

    def feature(kind: str, geometry: dict, **properties) -> None:
        features.append({"type": "Feature", "geometry": geometry, "properties": {"kind": kind, **properties}})

    for row in plan.park.rows:
        feature("panel_row", _polygon_geometry(plan, row.polygon), row=row.number)
    for trench in plan.trenches:
        feature(
            "trench",
            {"type": "LineString", "coordinates": _lonlat(plan, trench.ne_m)},
            name=trench.name,
            rover=trench.rover,
        )
    feature("geofence", _polygon_geometry(plan, plan.geofence), max_altitude_m=plan.config.geofence.max_altitude_m)
    step = max(1, int(round(GEOJSON_PATH_STEP_S / (refs[plan.leader].t[1] - refs[plan.leader].t[0]))))
    for v in mission.vehicles:
        ref = refs[v.name]
        ll = plan.frame.to_geodetic(ref.pos[::step])
        coords = [[float(lon), float(lat), float(alt)] for lat, lon, alt in ll]
        role = "leader" if v.name == plan.leader else "follower" if v.follow else "trench"
        feature(
            "planned_path",
            {"type": "LineString", "coordinates": coords},
            vehicle=v.name,
            vehicle_type=v.type,
            role=role,
        )
    ned, _ = vehicle_waypoints(mission, plan.leader)
    for i, (lat, lon, alt) in enumerate(plan.frame.to_geodetic(ned)):
        feature(
            "leader_waypoint",
            {"type": "Point", "coordinates": [float(lon), float(lat), float(alt)]},
            index=i,
            vehicle=plan.leader,
            command=MAV_CMD_NAV_WAYPOINT,
            frame=MAV_FRAME_GLOBAL,
        )
    return {"type": "FeatureCollection", "features": features}
