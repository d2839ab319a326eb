"""The geofence plan as zones: polygons and circles, inclusion and exclusion (pure, no server)."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from sitl.fence_zones import build_zones, point_in_polygon
from sitl.mission_items import MissionItem

LAT0, LON0, ALT0 = 47.397742, 8.545594, 488.0
M_PER_DEG = 111_320.0


def at(north: float, east: float, command: int, param1: float) -> MissionItem:
    lat = LAT0 + north / M_PER_DEG
    lon = LON0 + east / (M_PER_DEG * math.cos(math.radians(LAT0)))
    return MissionItem(
        mavlink.MAV_FRAME_GLOBAL_INT, command, 1, (param1, 0.0, 0.0, 0.0), round(lat * 1e7), round(lon * 1e7), 0.0
    )


def square(half: float, command: int) -> list[MissionItem]:
    return [at(n, e, command, 4) for n, e in [(-half, -half), (-half, half), (half, half), (half, -half)]]


def test_point_in_polygon_even_odd() -> None:
    poly = ((0.0, 0.0), (0.0, 10.0), (10.0, 10.0), (10.0, 0.0))
    assert point_in_polygon((5.0, 5.0), poly) and not point_in_polygon((11.0, 5.0), poly)
    assert not point_in_polygon((5.0, -0.1), poly)


def test_inclusion_polygon_with_an_exclusion_circle_inside() -> None:
    items = square(20.0, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)
    items.append(at(10.0, 0.0, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 3.0))
    zones = build_zones(items, LAT0, LON0, ALT0)
    assert [(z.inclusion, len(z.polygon)) for z in zones] == [(True, 4), (False, 0)]
    inclusion, exclusion = zones
    assert inclusion.contains((0.0, 0.0)) and not inclusion.contains((21.0, 0.0))
    assert exclusion.contains((10.0, 2.5)) and not exclusion.contains((10.0, 3.5))
    assert abs(exclusion.center[0] - 10.0) < 0.05 and abs(exclusion.center[1]) < 0.05


def test_two_inclusion_circles_are_a_union() -> None:
    items = [
        at(0.0, 0.0, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 5.0),
        at(0.0, 20.0, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 5.0),
    ]
    a, b = build_zones(items, LAT0, LON0, ALT0)
    inside_any = [a.contains(p) or b.contains(p) for p in [(0.0, 0.0), (0.0, 20.0), (0.0, 10.0)]]
    assert inside_any == [True, True, False]
