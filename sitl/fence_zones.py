"""The geofence plan of one vehicle as zones in its world NED frame: polygons and circles.

Built from the FENCE plan of ``sitl.mission_protocol`` (rebuilt whenever that plan is replaced):
consecutive NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION items make one polygon of param1
vertices, NAV_FENCE_CIRCLE_INCLUSION / _EXCLUSION one circle of radius param1 around its point;
NAV_FENCE_RETURN_POINT is stored but not used.  As PX4's geofence: inside = inside at least one
inclusion zone (when there is any) and inside no exclusion zone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import pymap3d
from pymavlink.dialects.v20 import common as mavlink

from .mission_items import CIRCLE_COMMANDS, POLYGON_COMMANDS, MissionItem

if TYPE_CHECKING:
    from .firmware import Firmware

Point = tuple[float, float]  # north, east [m]


@dataclass(frozen=True)
class Zone:
    inclusion: bool
    polygon: tuple[Point, ...] = ()  # empty: a circle
    center: Point = (0.0, 0.0)
    radius: float = 0.0

    def contains(self, p: Point) -> bool:
        if not self.polygon:
            return math.hypot(p[0] - self.center[0], p[1] - self.center[1]) <= self.radius
        return point_in_polygon(p, self.polygon)


def point_in_polygon(p: Point, polygon: tuple[Point, ...]) -> bool:
    """Even-odd rule (ray casting along +east)."""
    inside = False
    n = len(polygon)
    for i in range(n):
        (n1, e1), (n2, e2) = polygon[i], polygon[(i + 1) % n]
        if (n1 > p[0]) != (n2 > p[0]):
            e_cross = e1 + (p[0] - n1) * (e2 - e1) / (n2 - n1)
            if p[1] < e_cross:
                inside = not inside
    return inside


def build_zones(items: list[MissionItem], lat0: float, lon0: float, alt0: float) -> list[Zone]:
    def ne(item: MissionItem) -> Point:
        lat, lon = item.lat_lon
        n, e, _ = pymap3d.geodetic2ned(lat, lon, alt0, lat0, lon0, alt0)
        return float(n), float(e)

    zones: list[Zone] = []
    i = 0
    while i < len(items):
        item = items[i]
        cmd = item.command
        if cmd in POLYGON_COMMANDS:
            count = max(round(item.params[0]), 1)
            vertices = tuple(ne(v) for v in items[i : i + count] if v.command == cmd)
            zones.append(Zone(cmd == mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, polygon=vertices))
            i += count
            continue
        if cmd in CIRCLE_COMMANDS:
            inclusion = cmd == mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
            zones.append(Zone(inclusion, center=ne(item), radius=item.params[0]))
        i += 1
    return zones


class FenceZones:
    """The zones of a firmware's FENCE plan, rebuilt when the plan changes."""

    def __init__(self, firmware: Firmware) -> None:
        self._fw = firmware
        self._source: list[MissionItem] | None = None
        self.zones: list[Zone] = []

    def _refresh(self) -> None:
        mission = getattr(self._fw, "mission", None)
        items = mission.plans[mavlink.MAV_MISSION_TYPE_FENCE] if mission is not None else []
        if items is not self._source:
            g = self._fw.geo
            self.zones = build_zones(items, g.lat_deg, g.lon_deg, g.alt_m)
            self._source = items

    def breached(self, *points: Point) -> bool:
        """Any of ``points`` (north, east) is outside the fence."""
        self._refresh()
        if not self.zones:
            return False
        inclusions = [z for z in self.zones if z.inclusion]
        exclusions = [z for z in self.zones if not z.inclusion]
        for p in points:
            if inclusions and not any(z.contains(p) for z in inclusions):
                return True
            if any(z.contains(p) for z in exclusions):
                return True
        return False
