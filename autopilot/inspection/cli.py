"""`formation mission check MISSION` and `formation mission plan MISSION --out DIR`.

``check`` loads the mission, checks its plan (autopilot.inspection.checks) and prints a summary;
``plan`` checks too, then writes each vehicle's QGroundControl ``.plan`` and WPL 110 ``.waypoints``
(for ``--firmware px4|ardupilot``, ending with ``--end rtl|land``), ``plan.geojson`` and ``plan.png``.
Errors are ``MissionError``: one line, exit status 2 (autopilot.cli).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from ..mission import MissionError, load_mission
from .checks import SAMPLE_DT_S, PlanSummary, check_mission, nominal_references
from .export import plan_geojson, write_plan_files
from .maps import write_plan_map
from .mission_items import FIRMWARES, MISSION_ENDS


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", required=True, parser_class=type(p))
    check = sub.add_parser("check", help="validate a mission and print its plan summary")
    check.add_argument("mission", help="mission file (TOML)")
    plan = sub.add_parser("plan", help="write .plan files, GeoJSON and a map of an inspection mission")
    plan.add_argument("mission", help="mission file (TOML)")
    plan.add_argument("--out", type=Path, default=Path("out"), metavar="DIR", help="output folder (default ./out)")
    plan.add_argument(
        "--firmware", choices=FIRMWARES, default="px4", help="autopilot the mission files are for (default px4)"
    )
    plan.add_argument(
        "--end",
        choices=MISSION_ENDS,
        default="rtl",
        help="after the last waypoint: return to launch and land there (default), or land on the spot",
    )
    reference = sub.add_parser("reference", help="print the mission file key reference (Markdown)")
    reference.add_argument("--write", action="store_true", help="update docs/missions.md between its markers")


def summary_table(summary: PlanSummary) -> Table:
    table = Table(title=f"{summary.name}: plan", show_header=False)
    table.add_column("item")
    table.add_column("value", justify="right")
    table.add_row("duration", f"{summary.duration_s:.1f} s")
    for name, distance in summary.distance_m.items():
        table.add_row(f"distance {name}", f"{distance:.1f} m")
    sep, a, b, t = summary.min_separation
    table.add_row("closest approach", f"{sep:.2f} m ({a}-{b} at {t:.1f} s)" if a else "— (one vehicle)")
    if summary.coverage is not None:
        table.add_row("passes", str(summary.passes) if summary.passes else "from leader_path_file")
        table.add_row("rows covered", f"{summary.rows_covered} of {summary.rows}")
        table.add_row("expected coverage", f"{summary.coverage.fraction:.2%}")
    return table


def segment_table(summary: PlanSummary) -> Table:
    """Waypoint segments: length and time (length x 1.875 / speed_mps; speed_mps is the peak speed)."""
    table = Table(title=f"{summary.name}: waypoint segments")
    for column in ("vehicle", "segment", "length", "time"):
        table.add_column(column, justify="left" if column == "vehicle" else "right")
    for name, k, length, dt in summary.segments:
        table.add_row(name, str(k), f"{length:.1f} m", f"{dt:.1f} s")
    return table


def print_summary(console: Console, summary: PlanSummary) -> None:
    console.print(summary_table(summary))
    if summary.segments:
        console.print(segment_table(summary))
    for warning in summary.warnings:
        console.print(f"warning: {warning}", markup=False, highlight=False, soft_wrap=True)


def run(args: argparse.Namespace) -> int:
    if args.action == "reference":
        from .. import mission_reference

        return mission_reference.main(["--write"] if args.write else [])
    console = Console()
    mission = load_mission(args.mission)
    summary = check_mission(mission)
    if args.action == "check":
        print_summary(console, summary)
        n = len(summary.warnings)
        console.print(f"{args.mission}: ok" + (f" ({n} warning{'s' if n > 1 else ''})" if n else ""))
        return 0
    if mission.inspection is None:
        raise MissionError(f"{mission.source}: inspection: `mission plan` needs an [inspection] section")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    refs = nominal_references(mission, np.arange(0.0, mission.duration_s + 0.5 * SAMPLE_DT_S, SAMPLE_DT_S))
    written = write_plan_files(mission, out, args.firmware, args.end)
    geojson = out / "plan.geojson"
    geojson.write_text(json.dumps(plan_geojson(mission, refs)) + "\n", encoding="utf-8")
    written += [geojson, write_plan_map(out / "plan.png", mission.inspection_plan, refs, mission.name)]
    print_summary(console, summary)
    for path in written:
        console.print(f"wrote {path}")
    return 0
