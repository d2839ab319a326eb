"""Reports of a run: the Table-4-style table, metrics.json and the plots (headless matplotlib).

Input is, per controller, a list of ``VehicleTrace`` (see autopilot.metrics); `simulate` and `fly`
both produce that, so they report the same way.  Optional series a trace may carry in ``extra``:
``d_hat`` (n, 2) adaptive estimates, ``compensation`` (n, 2) D̂ plus the super-twisting integral,
``disturbance`` (n, 2) the true acceleration disturbance,
``roll_cmd``/``pitch_cmd`` (n,), ``thrust_cmd`` (n,).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from .control.registry import get_controller
from .metrics import VehicleTrace, offset_errors


def controller_label(name: str) -> str:
    """The registry's label of a controller (its name if it is not registered)."""
    try:
        return get_controller(name).label
    except ValueError:
        return name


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


def _rms_xy(v: dict) -> float | None:
    rx, ry = v["rms_error_m"]["x"], v["rms_error_m"]["y"]
    return None if rx is None or ry is None else (rx * rx + ry * ry) ** 0.5


SUMMARY_ROWS = (
    ("max e_xy after onset [m]", lambda v: _cm(v["max_xy_error_after_disturbance_m"])),
    ("settling [s]", lambda v: "never" if v["settling_time_s"] is None else f"{v['settling_time_s']:.2f}"),
    ("rms e_xy [m]", lambda v: _cm(_rms_xy(v))),
    ("thrust var [N/s]", lambda v: f"{v['thrust_total_variation_per_s']:.1f}"),
    ("tilt cmd var [rad/s]", lambda v: f"{v['tilt_cmd_total_variation_per_s']:.2f}"),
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
        for k, (label, fmt) in enumerate(SUMMARY_ROWS):
            table.add_row(name if k == 0 else "", label, *[fmt(results[c]["vehicles"][name]) for c in controllers],
                          end_section=k == len(SUMMARY_ROWS) - 1)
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


# --- plots --------------------------------------------------------------------------------------


def _figure(rows: int, cols: int, size=(11.0, 7.0)):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, figsize=size, squeeze=False)
    return plt, fig, axes


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_plots(out_dir: Path, mission_name: str, runs: dict[str, list[VehicleTrace]], onset_s: float) -> list[Path]:
    """Figures 4-20 equivalents; returns the files written."""
    written = []
    controllers = list(runs)
    # XY paths against references (Figs. 5-8, 20).
    plt, fig, axes = _figure(1, len(controllers), (5.0 * len(controllers), 5.0))
    for ax, c in zip(axes[0], controllers):
        for tr in runs[c]:
            line, = ax.plot(tr.pos[:, 1], tr.pos[:, 0], lw=1.0, label=tr.name)
            ax.plot(tr.ref_pos[:, 1], tr.ref_pos[:, 0], "--", lw=0.8, color=line.get_color())
        ax.set_title(f"{controller_label(c)}: XY (dashed: reference)")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.axis("equal")
        ax.legend(fontsize=7)
    written.append(_save(plt, fig, out_dir / "xy_paths.png"))
    # Per-axis tracking of every quad (Figs. 9-14, 17).
    for c in controllers:
        quads = [tr for tr in runs[c] if tr.kind == "quad"]
        plt, fig, axes = _figure(3, 1, (11.0, 8.0))
        for k, axis in enumerate(("north", "east", "down")):
            for tr in quads:
                line, = axes[k, 0].plot(tr.t, tr.pos[:, k], lw=1.0, label=tr.name)
                axes[k, 0].plot(tr.t, tr.ref_pos[:, k], "--", lw=0.8, color=line.get_color())
            axes[k, 0].set_ylabel(f"{axis} [m]")
        axes[0, 0].set_title(f"{controller_label(c)}: tracking (dashed: reference)")
        axes[0, 0].legend(fontsize=7)
        axes[2, 0].set_xlabel("t [s]")
        written.append(_save(plt, fig, out_dir / f"tracking_{c}.png"))
    # Errors over time per controller.
    plt, fig, axes = _figure(len(controllers), 1, (11.0, 2.8 * len(controllers)))
    for ax, c in zip(axes[:, 0], controllers):
        for tr in runs[c]:
            ax.semilogy(tr.t, np.maximum(tr.error_xy, 1e-6), lw=0.9, label=tr.name)
        ax.axvline(onset_s, color="k", lw=0.6, ls=":")
        ax.set_ylabel("|e_xy| [m]")
        ax.set_title(controller_label(c))
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    written.append(_save(plt, fig, out_dir / "errors.png"))
    # Adaptive estimates against the true disturbance (Figs. 9-14 insets).
    smc = [c for c in controllers if any("d_hat" in tr.extra for tr in runs[c])]
    if smc:
        plt, fig, axes = _figure(len(smc), 2, (11.0, 3.0 * len(smc)))
        for row, c in enumerate(smc):
            for k, axis in enumerate(("north", "east")):
                ax = axes[row, k]
                for tr in runs[c]:
                    if "d_hat" in tr.extra:
                        line, = ax.plot(tr.t, tr.extra["d_hat"][:, k], lw=0.9, label=f"D̂ {tr.name}")
                    if "compensation" in tr.extra:
                        ax.plot(tr.t, tr.extra["compensation"][:, k], ":", lw=0.9, color=line.get_color(),
                                label=f"D̂ + v {tr.name}")
                tr0 = next(tr for tr in runs[c] if "disturbance" in tr.extra)
                ax.plot(tr0.t, -tr0.extra["disturbance"][:, k], "k--", lw=0.8, label="-disturbance")
                ax.set_title(f"{controller_label(c)}: adaptive estimate, {axis}")
                ax.legend(fontsize=7)
        written.append(_save(plt, fig, out_dir / "adaptive_estimates.png"))
    # Commanded attitude (Figs. 15-16).
    plt, fig, axes = _figure(2, 1, (11.0, 6.0))
    for c in controllers:
        for tr in runs[c]:
            if "roll_cmd" in tr.extra:
                axes[0, 0].plot(tr.t, tr.extra["roll_cmd"], lw=0.7, label=f"{c} {tr.name}")
                axes[1, 0].plot(tr.t, tr.extra["pitch_cmd"], lw=0.7, label=f"{c} {tr.name}")
    axes[0, 0].set_ylabel("roll cmd [rad]")
    axes[1, 0].set_ylabel("pitch cmd [rad]")
    axes[1, 0].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=6, ncol=3)
    written.append(_save(plt, fig, out_dir / "attitude_cmd.png"))
    # Formation distance errors (Fig. 19).
    plt, fig, axes = _figure(1, 1, (11.0, 4.0))
    for c in controllers:
        by_name = {tr.name: tr for tr in runs[c]}
        for tr in runs[c]:
            if tr.follows:
                axes[0, 0].plot(tr.t, offset_errors(by_name[tr.follows], tr), lw=0.8, label=f"{c} {tr.follows}-{tr.name}")
    axes[0, 0].set_ylabel("|offset - desired| [m]")
    axes[0, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(f"{mission_name}: formation distance errors")
    axes[0, 0].legend(fontsize=7, ncol=3)
    written.append(_save(plt, fig, out_dir / "formation.png"))
    return written
