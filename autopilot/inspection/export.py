"""`formation mission plan` outputs: one QGroundControl ``.plan`` per vehicle and the plan as GeoJSON.

The leader's and the rovers' ``.plan`` hold exactly the waypoints their paths were planned through
(so importing the leader's as ``leader_path_file`` plans the same path); a follower's holds its
slot at the start of every geometric piece of the leader's path (pass ends and the clothoid/arc
joints of the turns).  Altitudes are relative to each vehicle's planned home, its start point on
the ground.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..control.trajectory import ReferenceSamples
from ..mission import Mission
from .checks import nominal_references
from .planner import InspectionPlan
from .waypoints import MAV_TYPE_GROUND_ROVER, MAV_TYPE_QUADROTOR, plan_document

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


def write_plan_files(mission: Mission, out_dir: Path) -> list[Path]:
    """``<vehicle>.plan`` for every vehicle; returns the files written."""
    plan = mission.inspection_plan
    cfg = plan.config
    fence = _fence_latlon(plan)
    written = []
    for v in mission.vehicles:
        ned, yaw = vehicle_waypoints(mission, v.name)
        geodetic = plan.frame.to_geodetic(ned)
        home = plan.frame.to_geodetic(np.array([[ned[0, 0], ned[0, 1], 0.0]]))[0]
        relative = np.column_stack([geodetic[:, :2], geodetic[:, 2] - cfg.origin.alt_m])
        quad = v.type == "quad"
        doc = plan_document(relative, np.degrees(yaw), (home[0], home[1], cfg.origin.alt_m),
                            MAV_TYPE_QUADROTOR if quad else MAV_TYPE_GROUND_ROVER,
                            cfg.ground_speed_mps if quad else cfg.limits.rover_speed_mps, fence)
        path = out_dir / f"{v.name}.plan"
        path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        written.append(path)
    return written


def _lonlat(plan: InspectionPlan, ne: np.ndarray) -> list[list[float]]:
    ll = plan.frame.to_geodetic(np.column_stack([ne, np.zeros(len(ne))]))
    return [[float(lon), float(lat)] for lat, lon, _ in ll]


def plan_geojson(mission: Mission, refs: dict[str, ReferenceSamples]) -> dict:
    """The park, trenches, geofence and every vehicle's planned path as a GeoJSON FeatureCollection."""
    plan = mission.inspection_plan
    features = []

    def feature(kind: str, geometry: dict, **properties) -> None:
        features.append({"type": "Feature", "geometry": geometry, "properties": {"kind": kind, **properties}})

    for row in plan.park.rows:
        outline = _lonlat(plan, np.asarray(row.polygon.exterior.coords))
        feature("panel_row", {"type": "Polygon", "coordinates": [outline]}, row=row.number)
    for trench in plan.trenches:
        feature("trench", {"type": "LineString", "coordinates": _lonlat(plan, trench.ne_m)}, name=trench.name,
                rover=trench.rover)
    feature("geofence", {"type": "Polygon", "coordinates": [_lonlat(plan, np.asarray(plan.geofence.exterior.coords))]},
            max_altitude_m=plan.config.geofence.max_altitude_m)
    step = max(1, int(round(GEOJSON_PATH_STEP_S / (refs[plan.leader].t[1] - refs[plan.leader].t[0]))))
    for v in mission.vehicles:
        ref = refs[v.name]
        ll = plan.frame.to_geodetic(ref.pos[::step])
        coords = [[float(lon), float(lat), float(alt)] for lat, lon, alt in ll]
        role = "leader" if v.name == plan.leader else "follower" if v.follow else "trench"
        feature("planned_path", {"type": "LineString", "coordinates": coords}, vehicle=v.name, vehicle_type=v.type,
                role=role)
    ned, _ = vehicle_waypoints(mission, plan.leader)
    for i, (lat, lon, alt) in enumerate(plan.frame.to_geodetic(ned)):
        feature("leader_waypoint", {"type": "Point", "coordinates": [float(lon), float(lat), float(alt)]}, index=i)
    return {"type": "FeatureCollection", "features": features}

