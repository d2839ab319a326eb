"""The report step every run ends with, shared by `simulate` and `fly`.

A run is, per controller, a list of ``VehicleTrace``; ``run_metrics`` turns one controller's
traces into its metrics over the time actually flown, ``write_run`` adds the flown coverage of an
inspection mission, writes metrics.json and (optionally) the plots and coverage maps.  `simulate`
calls it with one entry per controller it ran, `fly` with the one it flew, so both report alike.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from .inspection.coverage import CoverageReport, track_coverage
from .inspection.maps import write_coverage_map
from .metrics import VehicleTrace, controller_metrics
from .mission import Mission
from .report import write_metrics, write_plots

Runs = dict[str, list[VehicleTrace]]


def json_safe(value: Any) -> Any:
    """``value`` with every number finite or None (NaN, inf -> None; numpy scalars -> Python): metrics.json
    never carries a stale or infinite figure, and writing it never fails on one."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def run_metrics(mission: Mission, traces: list[VehicleTrace], duration_s: float | None = None) -> dict[str, Any]:
    """One controller's metrics over ``duration_s`` (default: the time flown); later report times are left out."""
    duration = float(traces[0].t[-1]) if duration_s is None else duration_s
    report_at = tuple(t for t in mission.report.at_s if t <= duration)
    return controller_metrics(traces, report_at, mission.disturbance.onset_s, mission.report.settle_band_m,
                              max(duration, 1e-9))


def flown_coverage(mission: Mission, runs: Runs) -> dict[str, CoverageReport]:
    """Panel area imaged by the quads' flown camera footprints, per controller; {} without [inspection]."""
    if mission.inspection is None:
        return {}
    plan = mission.inspection_plan
    return {c: track_coverage(plan.park, plan.camera, [(tr.t, tr.pos, tr.yaw) for tr in traces if tr.kind == "quad"])
            for c, traces in runs.items()}


def write_run(console: Console, out: Path, mission: Mission, runs: Runs, results: dict[str, dict],
              extra: dict[str, Any], *, plots: bool) -> list[Path]:
    """Coverage (inspection missions), metrics.json and the plots of a run; returns the files written."""
    coverage = flown_coverage(mission, runs)
    for c, report in coverage.items():
        console.print(f"{c}: {report.fraction:.2%} of the panel area imaged, {len(report.gaps)} gaps")
    if coverage:
        extra = {**extra, "coverage": {c: report.as_json() for c, report in coverage.items()}}
    out.mkdir(parents=True, exist_ok=True)
    write_metrics(out / "metrics.json", mission.name, json_safe(results), json_safe(extra))
    files = [out / "metrics.json"]
    if plots:
        figures = write_plots(out, mission.name, runs, mission.disturbance.onset_s)
        figures += [write_coverage_map(out / f"coverage_{c}.png", mission.inspection_plan, report,
                                       {tr.name: tr.pos[:, :2] for tr in runs[c] if tr.kind == "quad"}, mission.name)
                    for c, report in coverage.items()]
        console.print(f"wrote {len(figures)} plots to {out}/")
        files += figures
    return files
