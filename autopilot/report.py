"""Reports of a run: the Table-4-style table, the summary table and metrics.json (plots: autopilot.plots).

Input is, per controller, the metrics of ``autopilot.metrics``; `simulate` and `fly` both produce
them, so they report the same way. Errors are printed in mm (metrics.json stays in metres); every
label goes through ``autopilot.units.label`` so that its unit renders.
"""

from __future__ import annotations

import json
from pathlib import Path

from rich.console import Console
from rich.table import Table

from .plots import controller_label, write_plots  # write_plots re-exported: simulate and fly call it here
from .units import DASH, fixed, label, mm

NO_DISTURBANCE = "no disturbance in this mission"

# Table 4 of the paper (ANSTS-SMC vs AST-SMC at t = 45 s), |e| in metres, per (vehicle, axis).
PAPER_TABLE4_AT_S = 45.0
PAPER_TABLE4_M: dict[str, dict[tuple[str, str], float]] = {
    "ansts": {("leader", "x"): 0.0, ("leader", "y"): 0.01, ("f1", "x"): 0.01, ("f1", "y"): 0.02,
              ("f2", "x"): 0.01, ("f2", "y"): 0.02},
    "ast": {("leader", "x"): 0.05, ("leader", "y"): 0.05, ("f1", "x"): 0.1, ("f1", "y"): 0.1,
            ("f2", "x"): 0.05, ("f2", "y"): 0.1},
}


def error_mm(x: float | None) -> str:
    """An error in metres as mm; exactly 0 as "0", a nonzero error below the last digit as "<0.1" (not 0.0)."""
    if x == 0.0:
        return "0"
    if x is not None and abs(x) < 5e-5:
        return "<0.1"
    return mm(x)


def _error_rows(results: dict[str, dict], report_at: tuple[float, ...]):
    names = list(next(iter(results.values()))["vehicles"])
    for at in report_at:
        key = f"{at:.1f}"
        for name in names:
            for axis in "xy":
                yield at, name, axis, {c: r["vehicles"][name]["abs_error_at"][key][axis] for c, r in results.items()}


def table4(mission_name: str, results: dict[str, dict], report_at: tuple[float, ...]) -> Table:
    """Rows e_X, e_Y per vehicle at each report time; one column per controller (as Table 4)."""
    table = Table(title=label(f"{mission_name}: tracking error |e|", "mm"))
    table.add_column(label("tracking error"))
    for c in results:
        table.add_column(label(controller_label(c), "mm"), justify="right")
    for at, name, axis, values in _error_rows(results, report_at):
        table.add_row(f"e_{axis.upper()} {name} @ {at:.1f} s", *[error_mm(values[c]) for c in results])
    return table


def _mark(ours: float | None, paper: float) -> str:
    if ours is None:
        return DASH
    return f"{error_mm(ours)} " + ("[green]✔[/]" if ours <= paper + 1e-12 else "[red]✘[/]")


def paper_comparison(results: dict[str, dict], report_at: tuple[float, ...]) -> Table | None:
    """Table 4's values beside ours at 45 s (✔: ours ≤ the paper's); None if it does not apply."""
    compared = [c for c in results if c in PAPER_TABLE4_M]
    if not compared or PAPER_TABLE4_AT_S not in report_at:
        return None
    names = set(next(iter(results.values()))["vehicles"])
    if not {v for v, _ in PAPER_TABLE4_M["ansts"]} <= names:
        return None
    table = Table(title=label(f"Table 4 of the paper beside ours, |e| at {PAPER_TABLE4_AT_S:.0f} s", "mm")
                  + " (✔: ours ≤ the paper's)")
    table.add_column(label("tracking error"))
    for c in compared:
        table.add_column(label(f"{controller_label(c)} ours", "mm"), justify="right")
        table.add_column(label(f"{controller_label(c)} Table 4", "mm"), justify="right")
    for _at, name, axis, values in _error_rows(results, (PAPER_TABLE4_AT_S,)):
        if (name, axis) not in PAPER_TABLE4_M["ansts"]:
            continue
        row = [f"e_{axis.upper()} {name}"]
        for c in compared:
            paper = PAPER_TABLE4_M[c][(name, axis)]
            row += [_mark(values[c], paper), mm(paper, 0)]
        table.add_row(*row)
    return table


def _rms_xy(v: dict) -> float | None:
    rx, ry = v["rms_error_m"]["x"], v["rms_error_m"]["y"]
    return None if rx is None or ry is None else (rx * rx + ry * ry) ** 0.5


def _settling(v: dict) -> str:
    return "never" if v["settling_time_s"] is None else f"{v['settling_time_s']:.2f}"


SUMMARY_ROWS = (
    (label("max e_xy after onset", "mm"), lambda v: error_mm(v["max_xy_error_after_disturbance_m"])),
    (label("settling", "s"), _settling),
    (label("rms e_xy", "mm"), lambda v: error_mm(_rms_xy(v))),
    (label("thrust var", "N/s"), lambda v: fixed(v["thrust_total_variation_per_s"], 1)),
    (label("tilt cmd var", "rad/s"), lambda v: fixed(v["tilt_cmd_total_variation_per_s"], 2)),
)
DISTURBANCE_ROWS = 2  # the first two rows are about the disturbance


ESTIMATE_ROWS = (  # the realistic profile: what the companion believed, and the estimator's own error
    (label("est. max e_xy after onset", "mm"), lambda v: error_mm(v["estimated"]["max_xy_error_after_disturbance_m"])),
    (label("estimator max err_xy", "mm"), lambda v: error_mm(v["estimator"]["max_xy_error_m"])),
)


def summary_table(results: dict[str, dict], *, disturbed: bool = True) -> Table:
    controllers = list(results)
    title = "after the disturbance onset / over the run" if disturbed else f"over the run ({NO_DISTURBANCE})"
    table = Table(title=title)
    table.add_column("vehicle")
    table.add_column("metric")
    for c in controllers:
        table.add_column(escape_label(c), justify="right")
    names = list(next(iter(results.values()))["vehicles"])
    rows = SUMMARY_ROWS if disturbed else SUMMARY_ROWS[DISTURBANCE_ROWS:]
    for name in names:
        estimated = all("estimated" in results[c]["vehicles"][name] for c in controllers)
        shown = rows + (ESTIMATE_ROWS if estimated and disturbed else ())  # the first rows: the true error
        for k, (text, fmt) in enumerate(shown):
            table.add_row(name if k == 0 else "", text, *[fmt(results[c]["vehicles"][name]) for c in controllers],
                          end_section=k == len(shown) - 1)
    table.add_row("formation", label("rms offset error", "mm"),
                  *[error_mm(results[c]["formation"]["rms_offset_error_m"]) for c in controllers])
    return table


def escape_label(controller: str) -> str:
    return label(controller_label(controller))


def print_report(console: Console, mission_name: str, results: dict[str, dict], report_at: tuple[float, ...],
                 *, disturbed: bool = True) -> None:
    if report_at:
        console.print(table4(mission_name, results, report_at))
    else:
        console.print(f"{mission_name}: no report times in this mission (\\[report] at_s), no Table 4")
    comparison = paper_comparison(results, report_at)
    if comparison is not None:
        console.print(comparison)
    if not disturbed:
        console.print(f"{NO_DISTURBANCE}: no max after onset, no settling time")
    console.print(summary_table(results, disturbed=disturbed))


def write_metrics(path: Path, mission_name: str, results: dict[str, dict], extra: dict | None = None) -> None:
    doc = {"mission": mission_name, "results": results, **(extra or {})}
    path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")


__all__ = ["NO_DISTURBANCE", "PAPER_TABLE4_M", "controller_label", "paper_comparison", "print_report",
           "summary_table", "table4", "write_metrics", "write_plots"]
