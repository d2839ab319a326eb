"""GeoJSON rings per RFC 7946 section 3.1.6 in `mission plan`'s output; the park import takes either winding."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from inspection_helpers import BASE_MISSION, MISSIONS, write_mission
from shapely.geometry import LinearRing

from autopilot.cli import main
from autopilot.inspection.geodesy import LocalFrame
from autopilot.inspection.schema import GeodeticOrigin
from autopilot.mission import load_mission

FRAME = LocalFrame(GeodeticOrigin(47.397742, 8.545594, 488.0))  # BASE_MISSION's origin
PARAMETRIC = "rows = 4\nrow_length_m = 30.0\nrow_pitch_m = 6.0\npanel_width_m = 4.0\ntilt_deg = 25.0\n"


def _ring(ne: list[tuple[float, float]], ccw: bool) -> list[list[float]]:
    """A closed [lon, lat] ring through (north, east) vertices, wound as asked in lon/lat."""
    ring = [[float(lon), float(lat)] for lat, lon, _ in FRAME.to_geodetic([(n, e, 0.0) for n, e in ne])]
    ring.append(ring[0])
    return ring if LinearRing(ring).is_ccw == ccw else ring[::-1]


def _rows_geojson(exterior_ccw: bool) -> dict:
    """Three 30 m x 3 m rows 6 m apart; the middle one has a 2 m x 1 m hole wound against its exterior."""

    def row(east: float) -> list[tuple[float, float]]:
        return [(0.0, east - 1.5), (30.0, east - 1.5), (30.0, east + 1.5), (0.0, east + 1.5)]

    hole = [(10.0, 5.5), (12.0, 5.5), (12.0, 6.5), (10.0, 6.5)]
    features = []
    for east in (0.0, 6.0, 12.0):
        rings = [_ring(row(east), exterior_ccw)] + ([_ring(hole, not exterior_ccw)] if east == 6.0 else [])
        features.append({"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": rings}})
    return {"type": "FeatureCollection", "features": features}


def _mission_with_rows(tmp_path: Path, exterior_ccw: bool) -> Path:
    (tmp_path / "rows.geojson").write_text(json.dumps(_rows_geojson(exterior_ccw)))
    return write_mission(tmp_path, BASE_MISSION.replace(PARAMETRIC, 'geojson = "rows.geojson"\n'))


def _check_rfc7946(doc: dict) -> int:
    """Asserts every Polygon's exterior is counter-clockwise and its holes clockwise; returns the hole count."""
    holes = 0
    polygons = [f["geometry"]["coordinates"] for f in doc["features"] if f["geometry"]["type"] == "Polygon"]
    assert polygons
    for rings in polygons:
        assert LinearRing(rings[0]).is_ccw, rings[0][:3]
        assert all(ring[0] == ring[-1] for ring in rings)
        for hole in rings[1:]:
            assert not LinearRing(hole).is_ccw
            holes += 1
    return holes


def test_plan_geojson_rings_counter_clockwise(tmp_path: Path):
    assert main(["mission", "plan", str(MISSIONS / "solar-small.toml"), "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "plan.geojson").read_text())
    assert _check_rfc7946(doc) == 0
    kinds = [f["properties"]["kind"] for f in doc["features"] if f["geometry"]["type"] == "Polygon"]
    assert kinds.count("panel_row") == 6 and kinds.count("geofence") == 1


@pytest.mark.parametrize("exterior_ccw", [True, False])
def test_holes_exported_clockwise(tmp_path: Path, exterior_ccw: bool):
    """Rows read in either winding, with a hole, come out exterior CCW and hole CW."""
    out = tmp_path / "out"
    assert main(["mission", "plan", str(_mission_with_rows(tmp_path, exterior_ccw)), "--out", str(out)]) == 0
    doc = json.loads((out / "plan.geojson").read_text())
    assert _check_rfc7946(doc) == 1


def test_park_import_takes_either_winding(tmp_path: Path):
    parks = []
    for ccw in (True, False):
        d = tmp_path / ("ccw" if ccw else "cw")
        d.mkdir()
        parks.append(load_mission(_mission_with_rows(d, ccw)).inspection_plan.park)
    a, b = parks
    assert len(a.rows) == len(b.rows) == 3
    assert a.azimuth_rad == pytest.approx(b.azimuth_rad, abs=1e-12) and a.pitch_m == pytest.approx(b.pitch_m)
    assert a.area_m2 == pytest.approx(b.area_m2, rel=1e-12) == pytest.approx(3 * 90.0 - 2.0, rel=1e-3)
    for ra, rb in zip(a.rows, b.rows, strict=True):
        assert ra.polygon.equals(rb.polygon) and len(ra.polygon.interiors) == len(rb.polygon.interiors)
        np.testing.assert_allclose(ra.polygon.centroid.coords, rb.polygon.centroid.coords, atol=1e-9)
