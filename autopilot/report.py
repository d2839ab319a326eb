"""Reports of a run: the Table-4-style table, the summary table and metrics.json (plots: autopilot.plots).

Input is, per controller, the metrics of ``autopilot.metrics``; `simulate` and `fly` both produce
them, so they report the same way.
"""

from __future__ import annotations

import json
from pathlib import Path

from rich.console import Console
from rich.table import Table

from .plots import controller_label, write_plots  # write_plots re-exported: simulate and fly call it here


def _cm(x: float | None) -> str:
    return "—" if x is None else f"{x:.4f}"


def table4(mission_name: str, results: dict[str, dict], report_at: tuple[float, ...]) -> Table:
    """Rows e_X, e_Y per vehicle at each report time; one column per controller (as Table 4)."""
    controllers = list(results)
    table = Table(title=f"{mission_name}: tracking error |e| [m]")
    table.add_column("Tracking error")
    for c in controllers:
        table.add_column(controller_label(c), justify="right")
    names = list(next(iter(results.values()))["vehicles"])
    for at in report_at:
        key = f"{at:.1f}"
        for name in names:
            for axis in "xy":
                row = [f"e_{axis.upper()} {name} @ {key} s"]
                row += [_cm(results[c]["vehicles"][name]["abs_error_at"][key][axis]) for c in controllers]
                table.add_row(*row)
    return table


def _fixed(x: float | None, digits: int) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _rms_xy(v: dict) -> float | None:
    rx, ry = v["rms_error_m"]["x"], v["rms_error_m"]["y"]
    return None if rx is None or ry is None else (rx * rx + ry * ry) ** 0.5


SUMMARY_ROWS = (
    ("max e_xy after onset [m]", lambda v: _cm(v["max_xy_error_after_disturbance_m"])),
    ("settling [s]", lambda v: "never" if v["settling_time_s"] is None else f"{v['settling_time_s']:.2f}"),
    ("rms e_xy [m]", lambda v: _cm(_rms_xy(v))),
    ("thrust var [N/s]", lambda v: _fixed(v["thrust_total_variation_per_s"], 1)),
    ("tilt cmd var [rad/s]", lambda v: _fixed(v["tilt_cmd_total_variation_per_s"], 2)),
)


ESTIMATE_ROWS = (
    ("est. max e_xy after onset [m]", lambda v: _cm(v["estimated"]["max_xy_error_after_disturbance_m"])),
    ("estimator max err_xy [m]", lambda v: _cm(v["estimator"]["max_xy_error_m"])),
)


def summary_table(results: dict[str, dict]) -> Table:
    controllers = list(results)
    table = Table(title="after the disturbance onset / over the run")
    table.add_column("vehicle")
    table.add_column("metric")
    for c in controllers:
        table.add_column(controller_label(c), justify="right")
    names = list(next(iter(results.values()))["vehicles"])
    for name in names:
        estimated = all("estimated" in results[c]["vehicles"][name] for c in controllers)
        rows = SUMMARY_ROWS + (ESTIMATE_ROWS if estimated else ())  # the first rows: the true error
        for k, (label, fmt) in enumerate(rows):
            table.add_row(name if k == 0 else "", label, *[fmt(results[c]["vehicles"][name]) for c in controllers],
                          end_section=k == len(rows) - 1)
    table.add_row("formation", "rms offset error [m]",
                  *[_cm(results[c]["formation"]["rms_offset_error_m"]) for c in controllers])
    return table


def print_report(console: Console, mission_name: str, results: dict[str, dict], report_at: tuple[float, ...]) -> None:
    if report_at:
        console.print(table4(mission_name, results, report_at))
    console.print(summary_table(results))


def write_metrics(path: Path, mission_name: str, results: dict[str, dict], extra: dict | None = None) -> None:
    doc = {"mission": mission_name, "results": results, **(extra or {})}
    path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")


__all__ = ["controller_label", "print_report", "summary_table", "table4", "write_metrics", "write_plots"]
