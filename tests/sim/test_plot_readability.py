"""The plots a reader can read: units on every axis, the reference visible on top with a legend
entry, the disturbance onset marked in every time plot, and a geodetic grid / scale bar on maps."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from autopilot import figure_io
from autopilot.cli import main
from autopilot.inspection.checks import SAMPLE_DT_S, nominal_references
from autopilot.inspection.coverage import track_coverage
from autopilot.inspection.maps import write_coverage_map
from autopilot.mission import load_mission

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
UNIT = re.compile(r"\[(m|mm|rad|s|m/s²|N|°)\]")
TIME_PLOTS = ("tracking_ansts", "errors", "adaptive_estimates", "attitude_cmd", "formation")


@pytest.fixture
def figures():
    """Every figure written while the test runs, by file stem (kept open for inspection)."""
    seen: dict[str, object] = {}

    def hook(fig, path: Path) -> None:
        seen[path.stem] = fig
    figure_io.FIGURE_HOOKS.append(hook)
    yield seen
    figure_io.FIGURE_HOOKS.remove(hook)


def _short_mission(tmp_path: Path) -> Path:
    text = (MISSIONS / "paper-spiral.toml").read_text()
    text = text.replace("duration_s = 60.0", "duration_s = 2.0").replace("onset_s = 40.0", "onset_s = 1.0")
    text = re.sub(r"\[report\]\nat_s = \[45.0\]", "[report]\nat_s = [1.5]", text)
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def _main_axes(fig):
    """The figure's panels, not the secondary (lat/lon) axes drawn on them."""
    return [ax for ax in fig.axes if not type(ax).__name__.startswith("SecondaryAxis")]


def _assert_units(name: str, fig) -> None:
    for ax in _main_axes(fig):
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert UNIT.search(label), f"{name}: axis label {label!r} has no unit in brackets"


def _legend_labels(ax) -> list[str]:
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def test_simulate_plots_label_units_reference_and_onset(tmp_path, figures):
    out = tmp_path / "run"
    assert main(["simulate", str(_short_mission(tmp_path)), "--controller", "ansts", "--rate", "100",
                 "--out", str(out)]) == 0
    assert {"xy_paths", *TIME_PLOTS} <= set(figures)
    for name, fig in figures.items():
        _assert_units(name, fig)
    for name in ("xy_paths", "tracking_ansts"):
        for ax in _main_axes(figures[name]):
            refs = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
            if not refs:
                continue  # the error panels of the tracking figure
            flown = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-" and ln.get_label() in
                     ("leader", "f1", "f2", "ugv")]
            assert flown and min(r.get_zorder() for r in refs) > max(f.get_zorder() for f in flown), name
            assert "reference" in _legend_labels(ax), name
    for name in TIME_PLOTS:
        for ax in _main_axes(figures[name]):
            onset = [ln for ln in ax.get_lines() if ln.get_label() == figure_io.ONSET_LABEL]
            assert onset and np.allclose(onset[0].get_xdata(), 1.0), f"{name}: no onset marker"
    tracking = _main_axes(figures["tracking_ansts"])
    assert any("[mm]" in ax.get_ylabel() for ax in tracking), "tracking errors not zoomed to mm"
    assert "[mm]" in _main_axes(figures["errors"])[0].get_ylabel()


def _assert_map(name: str, fig) -> None:
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    _assert_units(name, fig)
    ax = _main_axes(fig)[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("east [m]", "north [m]")
    secondary = list(ax.child_axes)
    labels = {a.get_xlabel() or a.get_ylabel() for a in secondary}
    assert labels == {"longitude [°]", "latitude [°]"}, name
    fig.canvas.draw()
    ticks = [t.get_text() for a in secondary for t in (a.get_xticklabels() + a.get_yticklabels())]
    assert any(t.endswith("°") for t in ticks), name
    assert any(isinstance(a, AnchoredSizeBar) for a in ax.artists), f"{name}: no scale bar"
    assert any(getattr(t, "get_text", lambda: "")() == "N" for t in ax.texts), f"{name}: no north arrow"


def test_plan_and_coverage_maps_carry_lat_lon_and_scale_bar(tmp_path, figures):
    mission_file = MISSIONS / "solar-small.toml"
    assert main(["mission", "plan", str(mission_file), "--out", str(tmp_path)]) == 0
    _assert_map("plan", figures["plan"])
    mission = load_mission(mission_file)
    plan = mission.inspection_plan
    refs = nominal_references(mission, np.arange(0.0, mission.duration_s, 10 * SAMPLE_DT_S))
    quads = {q: refs[q] for q in plan.quads}
    report = track_coverage(plan.park, plan.camera, [(r.t, r.pos, r.yaw) for r in quads.values()])
    write_coverage_map(tmp_path / "coverage_ansts.png", plan, report,
                       {q: r.pos[:, :2] for q, r in quads.items()}, mission.name)
    _assert_map("coverage_ansts", figures["coverage_ansts"])
