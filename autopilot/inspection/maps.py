"""PNG maps (headless matplotlib, east right, north up): the plan and the coverage of a flight."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from ..control.trajectory import ReferenceSamples
from ..figure_io import pyplot, save_figure
from .coverage import CoverageReport, footprint_corners
from .geodesy import LocalFrame
from .planner import InspectionPlan

FOOTPRINT_EVERY_S = 2.0


def _geodetic_grid(ax, frame: LocalFrame) -> None:
    """Latitude (right) and longitude (top) axes in degrees about the mission's geodetic origin.

    Over a park the NE <-> lat/lon map is affine to well under a millimetre, so the secondary axes
    use the local degrees per metre of ``frame`` at its origin.
    """
    o = frame.origin
    probe = frame.to_geodetic(np.array([[1000.0, 0.0, 0.0], [0.0, 1000.0, 0.0]]))
    lat_per_m = (probe[0, 0] - o.lat_deg) / 1000.0
    lon_per_m = (probe[1, 1] - o.lon_deg) / 1000.0
    top = ax.secondary_xaxis("top", functions=(lambda e: o.lon_deg + lon_per_m * e,
                                               lambda lon: (lon - o.lon_deg) / lon_per_m))
    right = ax.secondary_yaxis("right", functions=(lambda n: o.lat_deg + lat_per_m * n,
                                                   lambda lat: (lat - o.lat_deg) / lat_per_m))
    top.set_xlabel("longitude [°]", fontsize=8)
    right.set_ylabel("latitude [°]", fontsize=8)
    for sec in (top, right):
        sec.tick_params(labelsize=7)
    top.xaxis.set_major_formatter(_degrees())
    right.yaxis.set_major_formatter(_degrees())
    ax.grid(True, color="#bbbbbb", lw=0.4, alpha=0.6)


def _degrees():
    from matplotlib.ticker import FuncFormatter

    return FuncFormatter(lambda v, _pos: f"{v:.5f}°")


def _scale_bar_and_north(ax) -> None:
    """A scale bar (a round length near a fifth of the view) and a north arrow, bottom left / top left."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar  # type: ignore[import-untyped]

    x0, x1 = ax.get_xlim()
    span = abs(x1 - x0) / 5.0
    length = float(10 ** np.floor(np.log10(span)))
    length *= 5.0 if span >= 5 * length else 2.0 if span >= 2 * length else 1.0
    ax.add_artist(AnchoredSizeBar(ax.transData, length, f"{length:g} m", "lower left", pad=0.4,
                                  frameon=True, size_vertical=0.0, color="k", fontproperties={"size": 7}))
    ax.annotate("N", xy=(0.05, 0.95), xytext=(0.05, 0.85), xycoords="axes fraction", ha="center", va="center",
                fontsize=9, fontweight="bold", arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 1.2})


def _draw_geometry(ax, geometry: BaseGeometry, **style) -> None:
    """Fill the polygons of a (north, east) geometry, holes left open."""
    from matplotlib.patches import PathPatch
    from matplotlib.path import Path as MplPath

    for poly in shapely.get_parts(geometry):
        if poly.geom_type != "Polygon" or poly.is_empty:
            continue
        rings = [np.asarray(poly.exterior.coords)] + [np.asarray(r.coords) for r in poly.interiors]
        vertices = np.concatenate([r[:, ::-1] for r in rings])
        codes = np.concatenate([[MplPath.MOVETO] + [MplPath.LINETO] * (len(r) - 2) + [MplPath.CLOSEPOLY]
                                for r in rings])
        ax.add_patch(PathPatch(MplPath(vertices, codes), **style))


def _draw_site(ax, plan: InspectionPlan) -> None:
    for row in plan.park.rows:
        _draw_geometry(ax, row.polygon, facecolor="#9bb7d4", edgecolor="#34506e", lw=0.6)
        c = row.polygon.centroid
        ax.annotate(str(row.number), (c.y, c.x), fontsize=7, ha="center", va="center", color="#1d2f40")
    fence = np.asarray(plan.geofence.exterior.coords)
    ax.plot(fence[:, 1], fence[:, 0], color="#c0392b", ls="--", lw=1.0, label="geofence")
    for trench in plan.trenches:
        ax.plot(trench.ne_m[:, 1], trench.ne_m[:, 0], color="#8e5b2e", lw=3.0, alpha=0.5, label=f"trench {trench.name}")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal")


def _save(plan: InspectionPlan, fig, ax, path: Path) -> Path:
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=4)
    ax.autoscale_view()
    _geodetic_grid(ax, plan.frame)
    _scale_bar_and_north(ax)
    return save_figure(fig, path)


def write_plan_map(path: Path, plan: InspectionPlan, refs: dict[str, ReferenceSamples], title: str) -> Path:
    """Park, trenches, geofence, every planned path and the quads' camera footprints."""
    fig, ax = pyplot().subplots(figsize=(9.0, 8.0))
    _draw_site(ax, plan)
    for name, ref in refs.items():
        line, = ax.plot(ref.pos[:, 1], ref.pos[:, 0], lw=1.0, label=name)
        if name in plan.quads:
            dt = ref.t[1] - ref.t[0]
            every = slice(None, None, max(1, int(round(FOOTPRINT_EVERY_S / dt))))
            for corners in footprint_corners(ref.pos[every], ref.yaw[every], plan.camera, plan.park.panel_top_down_m):
                ax.fill(corners[:, 1], corners[:, 0], color=line.get_color(), alpha=0.08, lw=0)
    waypoints = plan.paths[plan.leader].waypoints
    ax.plot(waypoints[:, 1], waypoints[:, 0], "k.", ms=5, label=f"{plan.leader} waypoints")
    ax.set_title(f"{title}: plan (footprints every {FOOTPRINT_EVERY_S:g} s)")
    return _save(plan, fig, ax, path)


def write_coverage_map(path: Path, plan: InspectionPlan, report: CoverageReport,
                       tracks: dict[str, np.ndarray], title: str) -> Path:
    """Imaged area, the gaps left in the rows and the flown (north, east) tracks."""
    fig, ax = pyplot().subplots(figsize=(9.0, 8.0))
    _draw_site(ax, plan)
    _draw_geometry(ax, report.imaged, facecolor="#2ecc71", alpha=0.25, lw=0)
    for row in plan.park.rows:
        _draw_geometry(ax, row.polygon.difference(report.imaged), facecolor="#e74c3c", edgecolor="#e74c3c", lw=0.5)
    for name, ne in tracks.items():
        ax.plot(ne[:, 1], ne[:, 0], lw=0.9, label=name)
    ax.set_title(f"{title}: {report.fraction:.2%} of the panel area imaged, {len(report.gaps)} gaps (red)")
    return _save(plan, fig, ax, path)
