"""QGroundControl .plan export and import, WPL 110 import, GeoJSON park import and plan export."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from inspection_helpers import MISSIONS, write_mission

from autopilot.cli import main
from autopilot.config import ConfigError
from autopilot.inspection.geodesy import LocalFrame
from autopilot.inspection.schema import GeodeticOrigin
from autopilot.inspection.waypoints import read_waypoint_file
from autopilot.mission import load_mission

ORIGIN = GeodeticOrigin(47.397742, 8.545594, 488.0)
FRAME = LocalFrame(ORIGIN)


@pytest.fixture(scope="module")
def small_plan(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plan")
    assert main(["mission", "plan", str(MISSIONS / "solar-small.toml"), "--out", str(out)]) == 0
    return out


def test_plan_outputs(small_plan: Path):
    names = {p.name for p in small_plan.iterdir()}
    vehicles = ("lead", "left", "right", "ugv")
    assert names == {f"{v}.{ext}" for v in vehicles for ext in ("plan", "waypoints")} | {"plan.geojson", "plan.png"}
    assert (small_plan / "plan.png").stat().st_size > 20_000


@pytest.mark.parametrize("vehicle, vehicle_type", [("lead", 2), ("left", 2), ("ugv", 10)])
def test_plan_file_structure(small_plan: Path, vehicle: str, vehicle_type: int):
    doc = json.loads((small_plan / f"{vehicle}.plan").read_text())
    assert doc["fileType"] == "Plan" and doc["version"] == 1 and isinstance(doc["groundStation"], str)
    mission = doc["mission"]
    assert mission["version"] == 2 and mission["firmwareType"] == 12 and mission["vehicleType"] == vehicle_type
    assert mission["cruiseSpeed"] > 0 and mission["hoverSpeed"] > 0
    lat, lon, alt = mission["plannedHomePosition"]
    assert alt == ORIGIN.alt_m and abs(lat - ORIGIN.lat_deg) < 0.01 and abs(lon - ORIGIN.lon_deg) < 0.01
    items = [item for item in mission["items"] if item["command"] == 16]  # takeoff ... RTL: test_mission_exports
    assert len(items) >= 2
    for item in items:
        assert item["type"] == "SimpleItem" and item["frame"] == 3 and item["autoContinue"] is True
        _hold, _acceptance, _pass_radius, yaw, wlat, wlon, walt = item["params"]
        assert 0.0 <= yaw < 360.0 and abs(wlat - lat) < 0.01 and abs(wlon - lon) < 0.01
        assert walt == pytest.approx(10.0 if vehicle_type == 2 else 0.0, abs=1e-6)
    fence = doc["geoFence"]
    assert fence["polygons"][0]["inclusion"] is True and len(fence["polygons"][0]["polygon"]) == 4
    assert doc["rallyPoints"]["points"] == []


def test_plan_round_trip(small_plan: Path, tmp_path: Path):
    """Our leader .plan, imported as leader_path_file, gives the same waypoints and the same path."""
    original = load_mission(MISSIONS / "solar-small.toml")
    (tmp_path / "lead.plan").write_text((small_plan / "lead.plan").read_text())
    text = (
        (MISSIONS / "solar-small.toml")
        .read_text()
        .replace("[inspection]\n", '[inspection]\nleader_path_file = "lead.plan"\n')
    )
    imported = load_mission(write_mission(tmp_path, text))
    a, b = original.inspection_plan.paths["lead"], imported.inspection_plan.paths["lead"]
    assert imported.inspection_plan.passes == 0
    np.testing.assert_allclose(b.waypoints, a.waypoints, atol=1e-6)
    assert b.duration == pytest.approx(a.duration, abs=1e-6)
    t = np.linspace(0.0, a.duration, 500)
    np.testing.assert_allclose(b.evaluate(t).pos, a.evaluate(t).pos, atol=1e-5)
    assert main(["mission", "check", str(tmp_path / "mission.toml")]) == 0


def _wpl(rows: list[tuple]) -> str:
    return "QGC WPL 110\n" + "".join("\t".join(str(v) for v in row) + "\n" for row in rows)


def test_wpl_import(tmp_path: Path):
    home_alt = 500.0  # home 12 m above the mission origin
    lat1, lon1, _ = pymap3d.ned2geodetic(50.0, 10.0, 0.0, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    lat2, lon2, _ = pymap3d.ned2geodetic(50.0, 30.0, 0.0, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m)
    path = tmp_path / "mission.waypoints"
    path.write_text(
        _wpl(
            [
                (0, 1, 0, 16, 0, 0, 0, 0, ORIGIN.lat_deg, ORIGIN.lon_deg, home_alt, 1),  # home
                (1, 0, 3, 22, 0, 0, 0, 0, 0, 0, 10, 1),  # takeoff: skipped
                (2, 0, 3, 16, 0, 0, 0, 0, lat1, lon1, 10, 1),  # 10 m above home
                (3, 0, 0, 178, 1, 4, -1, 0, 0, 0, 0, 1),  # DO_CHANGE_SPEED: skipped
                (4, 0, 0, 16, 0, 0, 0, 0, lat2, lon2, 515, 1),  # 515 m AMSL
            ]
        )
    )
    ned = read_waypoint_file(path, FRAME, "key")
    np.testing.assert_allclose(ned, [[50.0, 10.0, -22.0], [50.0, 30.0, -27.0]], atol=0.01)


def test_plan_import_skips_and_refuses(tmp_path: Path):
    def item(command, frame, lat, lon, alt, kind="SimpleItem"):
        return {"type": kind, "command": command, "frame": frame, "params": [0, 0, 0, None, lat, lon, alt]}

    items = [
        item(22, 3, 0, 0, 10),
        item(16, 3, 47.3978, 8.5456, 10),
        item(16, 6, 47.3979, 8.5456, 12),
        item(20, 2, 0, 0, 0),
    ]
    doc = {
        "fileType": "Plan",
        "version": 1,
        "mission": {"plannedHomePosition": [ORIGIN.lat_deg, ORIGIN.lon_deg, 488.0], "items": items},
    }
    path = tmp_path / "a.plan"
    path.write_text(json.dumps(doc))
    ned = read_waypoint_file(path, FRAME, "key")
    assert ned.shape == (2, 3) and ned[:, 2] == pytest.approx([-10.0, -12.0], abs=0.01)
    doc["mission"]["items"].append({"type": "ComplexItem", "complexItemType": "survey"})
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=r"key: .*a\.plan: mission\.items\[4\]: only SimpleItem .* 'survey'"):
        read_waypoint_file(path, FRAME, "key")
    doc["mission"]["items"] = [item(16, 10, 47.3978, 8.5456, 10), item(16, 3, 47.3979, 8.5456, 10)]
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=r"mission\.items\[0\]: frame 10 is not supported"):
        read_waypoint_file(path, FRAME, "key")


def test_unknown_waypoint_format(tmp_path: Path):
    path = tmp_path / "x.txt"
    path.write_text("hello\n")
    with pytest.raises(ConfigError, match=r"expected a QGroundControl \.plan"):
        read_waypoint_file(path, FRAME, "key")


def test_geojson_park_import():
    plan = load_mission(MISSIONS / "solar-large.toml").inspection_plan
    park = plan.park
    assert len(park.rows) == 15
    assert math.degrees(park.azimuth_rad) % 180.0 == pytest.approx(20.0, abs=0.01)
    assert park.pitch_m == pytest.approx(7.0, abs=0.01)
    assert all("features[" in row.source for row in park.rows)
    assert np.all(np.diff(park.row_offsets()) > 0)


def test_geojson_multipolygon_rows(tmp_path: Path):
    from inspection_helpers import BASE_MISSION

    def ring(east: float) -> list[list[float]]:
        ne = [(0.0, east - 1.5), (30.0, east - 1.5), (30.0, east + 1.5), (0.0, east + 1.5), (0.0, east - 1.5)]
        return [[lon, lat] for lat, lon, _ in FRAME.to_geodetic([(n, e, 0.0) for n, e in ne])]

    doc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "MultiPolygon", "coordinates": [[ring(0.0)], [ring(12.0)]]},
            },
            {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [ring(6.0)]}},
        ],
    }
    (tmp_path / "rows.geojson").write_text(json.dumps(doc))
    text = BASE_MISSION.replace(
        "rows = 4\nrow_length_m = 30.0\nrow_pitch_m = 6.0\npanel_width_m = 4.0\ntilt_deg = 25.0\n",
        'geojson = "rows.geojson"\n',
    )
    park = load_mission(write_mission(tmp_path, text)).inspection_plan.park
    assert [r.number for r in park.rows] == [1, 2, 3]
    assert park.pitch_m == pytest.approx(6.0, abs=1e-3)
    assert park.rows[1].source.endswith("features[1]")  # sorted across the park
    assert park.area_m2 == pytest.approx(3 * 90.0, rel=1e-3)


def test_plan_geojson(small_plan: Path):
    doc = json.loads((small_plan / "plan.geojson").read_text())
    assert doc["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds.count("panel_row") == 6 and kinds.count("trench") == 1 and kinds.count("geofence") == 1
    paths = {f["properties"]["vehicle"]: f for f in doc["features"] if f["properties"]["kind"] == "planned_path"}
    assert set(paths) == {"lead", "left", "right", "ugv"}
    lon, lat, alt = paths["lead"]["geometry"]["coordinates"][0]
    assert abs(lat - ORIGIN.lat_deg) < 0.01 and abs(lon - ORIGIN.lon_deg) < 0.01
    assert alt == pytest.approx(498.0, abs=0.01)
    assert kinds.count("leader_waypoint") == 4
