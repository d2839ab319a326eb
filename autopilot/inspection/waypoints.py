"""Waypoint files: QGroundControl ``.plan`` (JSON) export and import, MAVLink ``QGC WPL 110`` import.

Only ``MAV_CMD_NAV_WAYPOINT`` items become path points; takeoff, land, return-to-launch and DO_*
commands are skipped, other navigation commands are refused.  Altitudes are read in frame 0/5
(AMSL) or 3/6 (relative to the home position) and turned into NED down about the mission origin,
whose ``alt_m`` is the ground's altitude in the same datum.  Errors are ``ConfigError`` naming the
key, the file and the item or line.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..config import MAX_MAGNITUDE, ConfigError
from . import limits
from .geodesy import LocalFrame

MAV_CMD_NAV_WAYPOINT = 16
SKIPPED_COMMANDS = {20, 21, 22, 80, 93}  # RETURN_TO_LAUNCH, LAND, TAKEOFF, ROI, DELAY
FIRST_NON_NAV_COMMAND = 112  # CONDITION_*, DO_*, camera ... commands: skipped
FRAME_AMSL = {0, 5}  # MAV_FRAME_GLOBAL, GLOBAL_INT
FRAME_RELATIVE = {3, 6}  # MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT)
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2
MAV_TYPE_GROUND_ROVER = 10
WPL_HEADER = "QGC WPL 110"


def plan_document(points: np.ndarray, yaw_deg: np.ndarray, home: tuple[float, float, float], vehicle_type: int,
                  cruise_mps: float, fence_latlon: np.ndarray) -> dict:
    """A QGroundControl plan: ``points`` (n, 3) lat, lon (deg) and altitude relative to ``home`` (m).

    ``home``: lat, lon, AMSL altitude of the planned home position; ``fence_latlon`` (k, 2) the
    inclusion geofence.  Structure per QGroundControl's "Plan File Format".
    """
    items = [
        {"type": "SimpleItem", "command": MAV_CMD_NAV_WAYPOINT, "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
         "params": [0, 0, 0, float(yaw) % 360.0, float(lat), float(lon), float(alt)],
         "autoContinue": True, "doJumpId": i + 1, "Altitude": float(alt), "AltitudeMode": 1,
         "AMSLAltAboveTerrain": None}
        for i, ((lat, lon, alt), yaw) in enumerate(zip(points, yaw_deg, strict=True))
    ]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "mavformation",
        "mission": {
            "version": 2, "firmwareType": MAV_AUTOPILOT_PX4, "vehicleType": vehicle_type, "cruiseSpeed": cruise_mps,
            "hoverSpeed": cruise_mps, "globalPlanAltitudeMode": 1, "items": items,
            "plannedHomePosition": [float(home[0]), float(home[1]), float(home[2])],
        },
        "geoFence": {"version": 2, "circles": [],
                     "polygons": [{"version": 1, "inclusion": True,
                                   "polygon": [[float(a), float(b)] for a, b in fence_latlon]}]},
        "rallyPoints": {"version": 2, "points": []},
    }


def _is_path_point(command, where: str) -> bool:
    """True for a waypoint, False for a skipped command; refuses other navigation commands."""
    if command == MAV_CMD_NAV_WAYPOINT:
        return True
    if command in SKIPPED_COMMANDS or (isinstance(command, int) and command >= FIRST_NON_NAV_COMMAND):
        return False
    raise ConfigError(f"{where}: command {command!r} is not supported (only MAV_CMD_NAV_WAYPOINT = 16)")


def _amsl(frame, lat: float, lon: float, alt: float, home_alt: float, where: str) -> tuple[float, float, float]:
    """(lat, lon, AMSL altitude) of a waypoint given in ``frame``."""
    if frame in FRAME_AMSL:
        return lat, lon, alt
    if frame in FRAME_RELATIVE:
        return lat, lon, alt + home_alt
    raise ConfigError(f"{where}: frame {frame!r} is not supported (0/5 AMSL or 3/6 relative to home)")


def _number(value, where: str) -> float:
    if (isinstance(value, bool) or not isinstance(value, (int, float)) or abs(value) > MAX_MAGNITUDE
            or not math.isfinite(value)):
        raise ConfigError(f"{where}: expected a finite number of magnitude <= {MAX_MAGNITUDE:g}, got {value!r:.60}")
    return float(value)


def _read_plan(text: str, where: str) -> list[tuple[float, float, float]]:
    doc = limits.load_json(text, where)
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan" or not isinstance(doc.get("mission"), dict):
        raise ConfigError(f"{where}: not a QGroundControl plan (expected fileType \"Plan\" and a mission)")
    mission = doc["mission"]
    home = mission.get("plannedHomePosition")
    if not isinstance(home, list) or len(home) != 3:
        raise ConfigError(f"{where}: mission.plannedHomePosition: expected [lat, lon, alt]")
    home_alt = _number(home[2], f"{where}: mission.plannedHomePosition[2]")
    items = mission.get("items")
    if not isinstance(items, list):
        raise ConfigError(f"{where}: mission.items: expected a list")
    limits.check_count(len(items), limits.MAX_PLAN_ITEMS, f"{where}: mission.items", "items")
    points = []
    for i, item in enumerate(items):
        point = _plan_item(item, f"{where}: mission.items[{i}]", home_alt)
        if point is not None:
            points.append(point)
    return points


def _plan_item(item: Any, key: str, home_alt: float) -> tuple[float, float, float] | None:
    """The AMSL point of one SimpleItem of a .plan, or None for an item that is not on the path."""
    if not isinstance(item, dict) or item.get("type") != "SimpleItem":
        kind = item.get("complexItemType", item.get("type")) if isinstance(item, dict) else item
        raise ConfigError(f"{key}: only SimpleItem waypoints are supported, got {kind!r} "
                          "(convert surveys and corridors to waypoints in QGroundControl)")
    params = item.get("params")
    if not isinstance(params, list) or len(params) != 7:
        raise ConfigError(f"{key}.params: expected 7 values")
    if not _is_path_point(item.get("command"), key):
        return None
    lat, lon, alt = (_number(params[k], f"{key}.params[{k}]") for k in (4, 5, 6))
    return _amsl(item.get("frame"), lat, lon, alt, home_alt, key)


def _read_wpl(text: str, where: str) -> list[tuple[float, float, float]]:
    lines = text.splitlines()
    limits.check_count(len(lines) - 1, limits.MAX_PLAN_ITEMS, where, "rows")
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split()
        if len(fields) != 12:
            raise ConfigError(f"{where}:{n}: expected 12 fields (seq current frame command p1-p4 lat lon alt "
                              f"autocontinue), got {len(fields)}")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise ConfigError(f"{where}:{n}: expected numbers, got {line.strip()!r}") from None
        if not all(math.isfinite(v) and abs(v) <= MAX_MAGNITUDE for v in values):
            raise ConfigError(f"{where}:{n}: expected finite numbers of magnitude <= {MAX_MAGNITUDE:g}, "
                              f"got {line.strip()[:60]!r}")
        rows.append((n, values))
    if not rows:
        raise ConfigError(f"{where}: no waypoints after the {WPL_HEADER} header")
    home_alt = rows[0][1][10]  # the first row is the home position, altitude AMSL
    points = []
    for n, v in rows[1:]:
        if _is_path_point(int(v[3]), f"{where}:{n}"):
            points.append(_amsl(int(v[2]), v[8], v[9], v[10], home_alt, f"{where}:{n}"))
    return points


def read_waypoint_file(path: Path, frame: LocalFrame, key: str) -> np.ndarray:
    """NED (n, 3) waypoints of a ``.plan`` or WPL 110 file; errors start with ``key``."""
    text = limits.read_text(path, key)
    where = f"{key}: {path}"
    if text.lstrip().startswith(WPL_HEADER):
        points = _read_wpl(text.lstrip(), where)
    elif text.lstrip().startswith("{"):
        points = _read_plan(text, where)
    else:
        raise ConfigError(f"{where}: expected a QGroundControl .plan (JSON) or a '{WPL_HEADER}' waypoint file")
    limits.check_count(len(points), limits.MAX_WAYPOINTS, where, "waypoints")
    if len(points) < 2:
        raise ConfigError(f"{where}: expected at least 2 waypoints (MAV_CMD_NAV_WAYPOINT), got {len(points)}")
    p = np.array(points)
    return frame.to_ned(p[:, 0], p[:, 1], p[:, 2])
