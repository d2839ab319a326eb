"""Camera footprints and the panel area they image.

A nadir camera images a rectangle on the panel plane, ``across`` wide and ``along`` long in the
vehicle's heading frame, sized from the height above the panel tops and the field of view (or
given).  Along a track (positions and yaws at a steady rate) the imaged area is the union of the
convex hulls of consecutive footprints, i.e. the swept area.  ``coverage`` intersects it with
every panel row: fraction imaged overall and per row, and the gaps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from .park import Park
from .schema import CameraConfig

MIN_GAP_M2 = 0.01  # gaps smaller than this are numerical slivers, not holes in the imagery
TRACK_STEP_S = 0.1  # footprints are swept between samples this far apart


@dataclass(frozen=True)
class Camera:
    fov_rad: tuple[float, float] | None  # across, along
    footprint_m: tuple[float, float] | None  # fixed across, along size

    @classmethod
    def from_config(cls, cfg: CameraConfig) -> Camera:
        fov = None if cfg.fov_deg is None else (math.radians(cfg.fov_deg[0]), math.radians(cfg.fov_deg[1]))
        return cls(fov_rad=fov, footprint_m=cfg.footprint_m)

    def footprint(self, height_m) -> tuple[np.ndarray, np.ndarray]:
        """Across and along size of the footprint at heights above the panel tops (0 below them)."""
        h = np.maximum(np.asarray(height_m, dtype=float), 0.0)
        if self.footprint_m is not None:
            airborne = (h > 0.0).astype(float)
            return airborne * self.footprint_m[0], airborne * self.footprint_m[1]
        if self.fov_rad is None:
            raise ValueError("camera: neither a field of view nor a footprint")
        return 2.0 * h * math.tan(0.5 * self.fov_rad[0]), 2.0 * h * math.tan(0.5 * self.fov_rad[1])


def footprint_corners(pos: np.ndarray, yaw: np.ndarray, camera: Camera, panel_top_down: float) -> np.ndarray:
    """(n, 4, 2) north-east corners of the footprints at NED positions ``pos`` with headings ``yaw``."""
    across, along = camera.footprint(panel_top_down - pos[:, 2])
    fwd = np.column_stack([np.cos(yaw), np.sin(yaw)]) * (0.5 * along)[:, None]
    right = np.column_stack([-np.sin(yaw), np.cos(yaw)]) * (0.5 * across)[:, None]
    centre = pos[:, :2]
    return np.stack([centre + fwd + right, centre + fwd - right, centre - fwd - right, centre - fwd + right], axis=1)


def swept_area(tracks: list[tuple[np.ndarray, np.ndarray, np.ndarray]], camera: Camera,
               panel_top_down: float) -> BaseGeometry:
    """Union of the footprints swept along ``tracks`` of (t, NED pos, yaw), resampled every ``TRACK_STEP_S``."""
    hulls = []
    for t, pos, yaw in tracks:
        idx = np.unique(np.append(np.searchsorted(t, np.arange(t[0], t[-1], TRACK_STEP_S)), len(t) - 1))
        corners = footprint_corners(pos[idx], yaw[idx], camera, panel_top_down)
        pairs = np.concatenate([corners[:-1], corners[1:]], axis=1) if len(idx) > 1 else corners
        hulls.append(shapely.convex_hull(shapely.multipoints(pairs)))
    return shapely.union_all(np.concatenate(hulls)) if hulls else shapely.Polygon()


@dataclass(frozen=True)
class Gap:
    row: int  # 1-based row number
    area_m2: float
    centre_ne_m: tuple[float, float]
    along_m: tuple[float, float]  # from, to along the row, from the park's first row end


@dataclass(frozen=True)
class CoverageReport:
    fraction: float  # of the whole panel area
    per_row: tuple[float, ...]
    gaps: tuple[Gap, ...]
    imaged: BaseGeometry  # the swept footprints, for maps

    def as_json(self) -> dict:
        return {
            "fraction": self.fraction,
            "per_row": {str(i + 1): f for i, f in enumerate(self.per_row)},
            "gaps": [{"row": g.row, "area_m2": round(g.area_m2, 3), "centre_ne_m": [round(x, 2) for x in g.centre_ne_m],
                      "along_m": [round(x, 2) for x in g.along_m]} for g in self.gaps],
        }


def coverage(park: Park, imaged: BaseGeometry) -> CoverageReport:
    """How much of each panel row ``imaged`` (north-east geometry) covers."""
    start = park.extent(park.along)[0]
    per_row, gaps = [], []
    covered_area = 0.0
    for row in park.rows:
        covered = row.polygon.intersection(imaged).area
        covered_area += covered
        per_row.append(min(1.0, covered / row.polygon.area))
        for part in shapely.get_parts(row.polygon.difference(imaged)):
            if part.area < MIN_GAP_M2:
                continue
            along = np.asarray(part.exterior.coords) @ park.along - start
            c = part.centroid
            gaps.append(Gap(row.number, float(part.area), (float(c.x), float(c.y)),
                            (float(along.min()), float(along.max()))))
    return CoverageReport(fraction=min(1.0, covered_area / park.area_m2), per_row=tuple(per_row), gaps=tuple(gaps),
                          imaged=imaged)


def track_coverage(park: Park, camera: Camera,
                   tracks: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> CoverageReport:
    """Coverage of the footprints swept along ``tracks`` of (t, NED pos, yaw)."""
    return coverage(park, swept_area(tracks, camera, park.panel_top_down_m))
