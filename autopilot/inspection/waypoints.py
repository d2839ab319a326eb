"""Waypoint files read back: QGroundControl ``.plan``, MAVLink ``QGC WPL 110`` and our ``plan.geojson``.

``read_mission_file`` gives every item of a file in order (a WPL file's home row 0 apart) and the
path points: only ``MAV_CMD_NAV_WAYPOINT`` items are path points; takeoff, land, return-to-launch,
ROI, delay and every ``CONDITION_``/``DO_`` command are skipped, other navigation commands are
refused.  Altitudes are read in frame 0/5 (AMSL) or 3/6 (relative to the home position) and
``read_waypoint_file`` turns them into NED down about the mission origin, whose ``alt_m`` is the
ground's altitude in the same datum.  A GeoJSON FeatureCollection gives the ``Point`` features of
kind ``leader_waypoint`` (``[lon, lat, alt AMSL]``, ordered by their ``index``), as
``formation mission plan`` writes them.  Errors are ``ConfigError`` naming the key, the file and
the item, line or feature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import MAX_MAGNITUDE, ConfigError
from . import limits
from .geodesy import LocalFrame
from .mission_items import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, MissionItem

SKIPPED_COMMANDS = {20, 21, 22, 80, 93}  # RETURN_TO_LAUNCH, LAND, TAKEOFF, ROI, DELAY
FIRST_NON_NAV_COMMAND = 112  # CONDITION_*, DO_*, camera ... commands: skipped
FRAME_AMSL = {0, 5}  # MAV_FRAME_GLOBAL, GLOBAL_INT
FRAME_RELATIVE = {3, 6}  # MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT)
WPL_HEADER = "QGC WPL 110"
GEOJSON_WAYPOINT_KIND = "leader_waypoint"

Point = tuple[float, float, float]


@dataclass(frozen=True)
class MissionFile:
    """What a waypoint file holds: its items in order and the AMSL (lat, lon, alt) path points."""

    items: tuple[MissionItem, ...]
    points: tuple[Point, ...]
    home_amsl_m: float | None  # None for GeoJSON (its altitudes are AMSL)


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
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or abs(value) > MAX_MAGNITUDE
        or not math.isfinite(value)
    ):
        raise ConfigError(f"{where}: expected a finite number of magnitude <= {MAX_MAGNITUDE:g}, got {value!r:.60}")
    return float(value)


def _param(value) -> float:
    """A parameter of an item that is not a path point: a number, else NaN (QGC writes NaN as null)."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) <= MAX_MAGNITUDE
    return float(value) if ok else math.nan


def _read_plan(doc: dict, where: str) -> MissionFile:
    if doc.get("fileType") != "Plan" or not isinstance(doc.get("mission"), dict):
        raise ConfigError(f'{where}: not a QGroundControl plan (expected fileType "Plan" and a mission)')
    mission = doc["mission"]
    home = mission.get("plannedHomePosition")
    if not isinstance(home, list) or len(home) != 3:
        raise ConfigError(f"{where}: mission.plannedHomePosition: expected [lat, lon, alt]")
    home_alt = _number(home[2], f"{where}: mission.plannedHomePosition[2]")
    raw = mission.get("items")
    if not isinstance(raw, list):
        raise ConfigError(f"{where}: mission.items: expected a list")
    limits.check_count(len(raw), limits.MAX_PLAN_ITEMS, f"{where}: mission.items", "items")
    items, points = [], []
    for i, entry in enumerate(raw):
        item, point = _plan_item(entry, f"{where}: mission.items[{i}]", home_alt)
        items.append(item)
        if point is not None:
            points.append(point)
    return MissionFile(tuple(items), tuple(points), home_alt)


def _plan_item(entry: Any, key: str, home_alt: float) -> tuple[MissionItem, Point | None]:
    """One SimpleItem of a .plan and its AMSL point (None for an item that is not on the path)."""
    if not isinstance(entry, dict) or entry.get("type") != "SimpleItem":
        kind = entry.get("complexItemType", entry.get("type")) if isinstance(entry, dict) else entry
        raise ConfigError(
            f"{key}: only SimpleItem waypoints are supported, got {kind!r} "
            "(convert surveys and corridors to waypoints in QGroundControl)"
        )
    params = entry.get("params")
    if not isinstance(params, list) or len(params) != 7:
        raise ConfigError(f"{key}.params: expected 7 values")
    command: Any = entry.get("command")
    frame: Any = entry.get("frame")
    if not _is_path_point(command, key):
        return MissionItem(int(command), frame if isinstance(frame, int) else -1, tuple(map(_param, params))), None
    lat, lon, alt = (_number(params[k], f"{key}.params[{k}]") for k in (4, 5, 6))
    point = _amsl(frame, lat, lon, alt, home_alt, key)
    return MissionItem(MAV_CMD_NAV_WAYPOINT, int(frame), (*map(_param, params[:4]), lat, lon, alt)), point


def _read_wpl(text: str, where: str) -> MissionFile:
    lines = text.splitlines()
    limits.check_count(len(lines) - 1, limits.MAX_PLAN_ITEMS, where, "rows")
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.startswith("#"):  # mavwp skips comment lines too
            continue
        fields = line.split()
        if len(fields) != 12:
            raise ConfigError(
                f"{where}:{n}: expected 12 fields (seq current frame command p1-p4 lat lon alt "
                f"autocontinue), got {len(fields)}"
            )
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise ConfigError(f"{where}:{n}: expected numbers, got {line.strip()!r}") from None
        if not all(math.isfinite(v) and abs(v) <= MAX_MAGNITUDE for v in values):
            raise ConfigError(
                f"{where}:{n}: expected finite numbers of magnitude <= {MAX_MAGNITUDE:g}, got {line.strip()[:60]!r}"
            )
        rows.append((n, values))
    if not rows:
        raise ConfigError(f"{where}: no waypoints after the {WPL_HEADER} header")
    home_alt = rows[0][1][10]  # the first row is the home position, altitude AMSL
    items, points = [], []
    for n, v in rows[1:]:
        command, frame = int(v[3]), int(v[2])
        items.append(MissionItem(command, frame, tuple(v[4:11])))
        if _is_path_point(command, f"{where}:{n}"):
            points.append(_amsl(frame, v[8], v[9], v[10], home_alt, f"{where}:{n}"))
    return MissionFile(tuple(items), tuple(points), home_alt)


def _waypoint_feature(feature: Any, where: str) -> tuple[int, MissionItem] | None:
    """(index, item) of a ``leader_waypoint`` Point feature; None for any other feature."""
    props = feature.get("properties") if isinstance(feature, dict) else None
    if not isinstance(props, dict) or props.get("kind") != GEOJSON_WAYPOINT_KIND:
        return None
    geom = feature.get("geometry")
    coords = geom.get("coordinates") if isinstance(geom, dict) and geom.get("type") == "Point" else None
    if not isinstance(coords, list) or len(coords) != 3:
        raise ConfigError(f"{where}.geometry: expected a Point [lon, lat, alt AMSL]")
    lon, lat, alt = (_number(c, f"{where}.geometry.coordinates[{k}]") for k, c in enumerate(coords))
    command = props.get("command", MAV_CMD_NAV_WAYPOINT)
    index = props.get("index")
    if isinstance(index, bool) or not isinstance(index, int):
        raise ConfigError(f"{where}.properties.index: expected an integer, got {index!r:.60}")
    _is_path_point(command, f"{where}.properties")
    return index, MissionItem(command, MAV_FRAME_GLOBAL, (0.0, 0.0, 0.0, 0.0, lat, lon, alt))


def _read_geojson(doc: dict, where: str) -> MissionFile:
    features = doc.get("features")
    if doc.get("type") != "FeatureCollection" or not isinstance(features, list):
        raise ConfigError(f"{where}: expected a GeoJSON FeatureCollection")
    limits.check_count(len(features), limits.MAX_PLAN_ITEMS, f"{where}: features", "features")
    found = [w for i, f in enumerate(features) if (w := _waypoint_feature(f, f"{where}: features[{i}]"))]
    if not found:
        raise ConfigError(
            f'{where}: no Point features of kind "{GEOJSON_WAYPOINT_KIND}" (as `mission plan` writes them)'
        )
    found.sort(key=lambda w: w[0])
    items = tuple(item for _, item in found)
    return MissionFile(items, tuple(i.position for i in items if i.command == MAV_CMD_NAV_WAYPOINT), None)


def read_mission_file(path: Path, key: str) -> MissionFile:
    """The items and AMSL path points of a ``.plan``, WPL 110 or GeoJSON file; errors start with ``key``."""
    text = limits.read_text(path, key)
    where = f"{key}: {path}"
    if text.lstrip().startswith(WPL_HEADER):
        return _read_wpl(text.lstrip(), where)
    if text.lstrip().startswith("{"):
        doc = limits.load_json(text, where)
        if isinstance(doc, dict) and doc.get("type") == "FeatureCollection":
            return _read_geojson(doc, where)
        if not isinstance(doc, dict):
            raise ConfigError(f'{where}: not a QGroundControl plan (expected fileType "Plan" and a mission)')
        return _read_plan(doc, where)
    raise ConfigError(
        f"{where}: expected a QGroundControl .plan (JSON), a '{WPL_HEADER}' waypoint file or a "
        "GeoJSON FeatureCollection"
    )


def read_waypoint_file(path: Path, frame: LocalFrame, key: str) -> np.ndarray:
    """NED (n, 3) waypoints of a ``.plan``, WPL 110 or GeoJSON file; errors start with ``key``."""
    points = read_mission_file(path, key).points
    where = f"{key}: {path}"
    limits.check_count(len(points), limits.MAX_WAYPOINTS, where, "waypoints")
    if len(points) < 2:
        raise ConfigError(f"{where}: expected at least 2 waypoints (MAV_CMD_NAV_WAYPOINT), got {len(points)}")
    p = np.array(points)
    return frame.to_ned(p[:, 0], p[:, 1], p[:, 2])
