"""Panel rows of a solar park as shapely polygons in local (north, east) coordinates.

Rows come from the parametric layout, from lat/lon polygons or from a GeoJSON FeatureCollection;
``build_park`` checks they are valid, parallel and disjoint, and numbers them 1..n across the park
(row 2 to the right of row 1 looking along the rows' azimuth).  Errors are ``ConfigError`` naming
the key (or file and feature) and the row.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.validation import explain_validity

from ..config import ConfigError
from . import limits
from .geodesy import LocalFrame
from .schema import ParkConfig

PARALLEL_TOLERANCE_RAD = math.radians(5.0)


@dataclass(frozen=True)
class PanelRow:
    number: int  # 1-based, across the park
    polygon: Polygon  # horizontal outline, (north, east) metres
    source: str  # where it was defined, for messages


@dataclass(frozen=True)
class Park:
    rows: tuple[PanelRow, ...]
    azimuth_rad: float  # direction of the rows, clockwise from north
    pitch_m: float  # median centreline spacing
    panel_height_m: float

    @property
    def along(self) -> np.ndarray:
        """Unit (north, east) vector along the rows."""
        return np.array([math.cos(self.azimuth_rad), math.sin(self.azimuth_rad)])

    @property
    def across(self) -> np.ndarray:
        """Unit (north, east) vector to the right of ``along``: the direction of increasing row number."""
        return np.array([-math.sin(self.azimuth_rad), math.cos(self.azimuth_rad)])

    @property
    def panel_top_down_m(self) -> float:
        return -self.panel_height_m

    @property
    def area_m2(self) -> float:
        return float(sum(r.polygon.area for r in self.rows))

    def extent(self, direction: np.ndarray) -> tuple[float, float]:
        """Min and max of the rows' vertices projected on a (north, east) direction."""
        coords = np.concatenate([np.asarray(r.polygon.exterior.coords) for r in self.rows])
        proj = coords @ direction
        return float(proj.min()), float(proj.max())

    def row_offsets(self) -> np.ndarray:
        """Cross-track position of each row's centroid (along ``across``)."""
        return np.array([np.asarray(r.polygon.centroid.coords[0]) @ self.across for r in self.rows])


def _rectangle(start: np.ndarray, along: np.ndarray, across: np.ndarray, length: float, width: float) -> Polygon:
    half = 0.5 * width * across
    return Polygon([start - half, start + length * along - half, start + length * along + half, start + half])


def _parametric_rows(cfg: ParkConfig) -> tuple[list[tuple[Polygon, str]], float]:
    """Rectangles of the parametric layout and its azimuth."""
    for key in ("row_length_m", "row_pitch_m", "panel_width_m"):
        if getattr(cfg, key) is None:
            raise ConfigError(f"inspection.park.{key}: missing required key for a parametric park (a number)")
    assert cfg.row_length_m is not None and cfg.row_pitch_m is not None and cfg.panel_width_m is not None
    assert cfg.rows is not None
    az = math.radians(cfg.azimuth_deg)
    along = np.array([math.cos(az), math.sin(az)])
    across = np.array([-math.sin(az), math.cos(az)])
    width = cfg.panel_width_m * math.cos(math.radians(cfg.tilt_deg))
    if width >= cfg.row_pitch_m:
        raise ConfigError(f"inspection.park.row_pitch_m: rows {width:.2f} m wide (panel_width_m x cos tilt) overlap "
                          f"at a pitch of {cfg.row_pitch_m:g} m")
    start = np.asarray(cfg.first_row_ned_m, dtype=float)
    rows = [(_rectangle(start + i * cfg.row_pitch_m * across, along, across, cfg.row_length_m, width), f"row {i + 1}")
            for i in range(cfg.rows)]
    return rows, az


def _polygon(ne: np.ndarray, holes: list[np.ndarray], where: str) -> Polygon:
    if ne.shape[0] < 3:
        raise ConfigError(f"{where}: expected at least 3 vertices, got {ne.shape[0]}")
    poly = Polygon(ne, holes)
    if not poly.is_valid:
        raise ConfigError(f"{where}: invalid polygon ({explain_validity(poly)})")
    if poly.area < 1e-3:
        raise ConfigError(f"{where}: degenerate polygon (area {poly.area:.2g} m^2)")
    return poly


def _read_geojson(path: Path) -> Any:
    text = limits.read_text(path, "inspection.park.geojson")
    return limits.load_json(text, f"inspection.park.geojson: {path}")


def _feature_rows(feature: Any, frame: LocalFrame, where: str) -> list[tuple[Polygon, str]]:
    """The polygons of one GeoJSON feature (a Polygon or a MultiPolygon of [lon, lat] rings)."""
    geom = feature.get("geometry") if isinstance(feature, dict) else None
    kind = geom.get("type") if isinstance(geom, dict) else None
    if geom is None or kind not in ("Polygon", "MultiPolygon"):
        raise ConfigError(f"{where}: expected a Polygon or MultiPolygon geometry, got {kind!r}")
    parts = [geom["coordinates"]] if kind == "Polygon" else geom["coordinates"]
    rows = []
    for k, rings in enumerate(parts):
        label = where if kind == "Polygon" else f"{where}.coordinates[{k}]"
        try:
            ne = [frame.latlon_to_ne([(p[1], p[0]) for p in ring]) for ring in rings]
        except (TypeError, IndexError, ValueError):
            raise ConfigError(f"{label}: expected rings of [lon, lat] positions") from None
        if not ne:
            raise ConfigError(f"{label}: empty polygon")
        rows.append((_polygon(ne[0], ne[1:], label), label))
    return rows


def _geojson_rows(path: Path, frame: LocalFrame) -> list[tuple[Polygon, str]]:
    doc = _read_geojson(path)
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection" or not isinstance(doc.get("features"), list):
        raise ConfigError(f"inspection.park.geojson: {path}: expected a GeoJSON FeatureCollection")
    limits.check_count(len(doc["features"]), limits.MAX_ROWS, f"inspection.park.geojson: {path}", "features")
    rows = []
    for i, feature in enumerate(doc["features"]):
        rows += _feature_rows(feature, frame, f"inspection.park.geojson: {path}: features[{i}]")
    if not rows:
        raise ConfigError(f"inspection.park.geojson: {path}: no polygons")
    return rows


def _row_direction(poly: Polygon) -> float:
    """Azimuth (mod pi) of the long side of the polygon's minimum rotated rectangle."""
    rect = np.asarray(shapely.minimum_rotated_rectangle(poly).exterior.coords)
    sides = np.diff(rect[:3], axis=0)
    long_side = sides[int(np.argmax(np.hypot(sides[:, 0], sides[:, 1])))]
    return math.atan2(long_side[1], long_side[0]) % math.pi


def _mean_direction(angles: list[float]) -> float:
    """Circular mean of axial directions (mod pi)."""
    doubled = np.array(angles) * 2.0
    return (math.atan2(np.sin(doubled).mean(), np.cos(doubled).mean()) / 2.0) % math.pi


def _surveyed_rows(cfg: ParkConfig, frame: LocalFrame, mission_dir: Path) -> tuple[list[tuple[Polygon, str]], float]:
    """Rows given as lat/lon polygons or GeoJSON, and the park's azimuth (rows must be parallel)."""
    if cfg.polygons:
        limits.check_count(len(cfg.polygons), limits.MAX_ROWS, "inspection.park.polygons", "polygons")
        rows = [(_polygon(frame.latlon_to_ne(p.latlon), [], f"inspection.park.polygons[{i}]"),
                 f"inspection.park.polygons[{i}]") for i, p in enumerate(cfg.polygons)]
    else:
        assert cfg.geojson is not None
        rows = _geojson_rows(mission_dir / cfg.geojson, frame)
    directions = [_row_direction(p) for p, _ in rows]
    azimuth = _mean_direction(directions)
    for (_, where), d in zip(rows, directions, strict=True):
        off = abs((d - azimuth + math.pi / 2) % math.pi - math.pi / 2)
        if off > PARALLEL_TOLERANCE_RAD:
            raise ConfigError(f"{where}: row is {math.degrees(off):.1f} deg off the park's direction "
                              f"{math.degrees(azimuth):.1f} deg; rows must be parallel")
    return rows, azimuth


def _row_pitch(cfg: ParkConfig, rows: list[tuple[Polygon, str]], across: np.ndarray) -> float:
    """The given pitch of a parametric park, else the median spacing of the rows (one row: its width)."""
    if cfg.row_pitch_m is not None and cfg.rows is not None:
        return cfg.row_pitch_m
    if len(rows) > 1:
        offsets = np.array([np.asarray(p.centroid.coords[0]) @ across for p, _ in rows])
        return float(np.median(np.diff(offsets)))
    coords = np.asarray(rows[0][0].exterior.coords) @ across
    return float(coords.max() - coords.min())


def build_park(cfg: ParkConfig, frame: LocalFrame, mission_dir: Path) -> Park:
    """The park's rows, numbered across the park; raises ``ConfigError`` for a bad layout."""
    given = [k for k, present in (("rows", cfg.rows is not None), ("polygons", bool(cfg.polygons)),
                                  ("geojson", cfg.geojson is not None)) if present]
    if len(given) != 1:
        raise ConfigError("inspection.park: give exactly one of rows (parametric), polygons or geojson"
                          + (f", got {' and '.join(given)}" if given else ""))
    rows, azimuth = _parametric_rows(cfg) if cfg.rows is not None else _surveyed_rows(cfg, frame, mission_dir)
    across = np.array([-math.sin(azimuth), math.cos(azimuth)])
    rows.sort(key=lambda r: float(np.asarray(r[0].centroid.coords[0]) @ across))
    for (a, wa), (b, wb) in itertools.pairwise(rows):
        if a.intersects(b):
            raise ConfigError(f"{wb}: overlaps {wa}")
    return Park(rows=tuple(PanelRow(i + 1, p, w) for i, (p, w) in enumerate(rows)), azimuth_rad=azimuth,
                pitch_m=_row_pitch(cfg, rows, across), panel_height_m=cfg.panel_height_m)
