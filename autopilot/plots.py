"""The plots of a run (headless matplotlib): one function per figure, ``write_plots`` writes them all.

Input is, per controller, a list of ``VehicleTrace`` (see autopilot.metrics).  Optional series a
trace may carry in ``extra``: ``d_hat`` (n, 2) adaptive estimates, ``compensation`` (n, 2) D̂ plus
the super-twisting integral, ``disturbance`` (n, 2) the true acceleration disturbance,
``roll_cmd``/``pitch_cmd`` (n,), ``thrust_cmd`` (n,).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .control.registry import get_controller
from .metrics import VehicleTrace, offset_errors

Runs = dict[str, list[VehicleTrace]]


def controller_label(name: str) -> str:
    """The registry's label of a controller (its name if it is not registered)."""
    try:
        return get_controller(name).label
    except ValueError:
        return name


def _figure(rows: int, cols: int, size: tuple[float, float] = (11.0, 7.0)) -> tuple[Any, Any, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, figsize=size, squeeze=False)
    return plt, fig, axes


def _save(plt: Any, fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def xy_paths(path: Path, runs: Runs) -> Path:
    """XY paths against their references (Figs. 5-8, 20), one panel per controller."""
    controllers = list(runs)
    plt, fig, axes = _figure(1, len(controllers), (5.0 * len(controllers), 5.0))
    for ax, c in zip(axes[0], controllers, strict=True):
        for tr in runs[c]:
            line, = ax.plot(tr.pos[:, 1], tr.pos[:, 0], lw=1.0, label=tr.name)
            ax.plot(tr.ref_pos[:, 1], tr.ref_pos[:, 0], "--", lw=0.8, color=line.get_color())
        ax.set_title(f"{controller_label(c)}: XY (dashed: reference)")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.axis("equal")
        ax.legend(fontsize=7)
    return _save(plt, fig, path)


def tracking(path: Path, controller: str, traces: list[VehicleTrace]) -> Path:
    """Per-axis tracking of every quad (Figs. 9-14, 17)."""
    quads = [tr for tr in traces if tr.kind == "quad"]
    plt, fig, axes = _figure(3, 1, (11.0, 8.0))
    for k, axis in enumerate(("north", "east", "down")):
        for tr in quads:
            line, = axes[k, 0].plot(tr.t, tr.pos[:, k], lw=1.0, label=tr.name)
            axes[k, 0].plot(tr.t, tr.ref_pos[:, k], "--", lw=0.8, color=line.get_color())
        axes[k, 0].set_ylabel(f"{axis} [m]")
    axes[0, 0].set_title(f"{controller_label(controller)}: tracking (dashed: reference)")
    axes[0, 0].legend(fontsize=7)
    axes[2, 0].set_xlabel("t [s]")
    return _save(plt, fig, path)


def errors(path: Path, runs: Runs, onset_s: float) -> Path:
    """|e_xy| over time, one panel per controller, the disturbance onset marked."""
    controllers = list(runs)
    plt, fig, axes = _figure(len(controllers), 1, (11.0, 2.8 * len(controllers)))
    for ax, c in zip(axes[:, 0], controllers, strict=True):
        for tr in runs[c]:
            ax.semilogy(tr.t, np.maximum(tr.error_xy, 1e-6), lw=0.9, label=tr.name)
        ax.axvline(onset_s, color="k", lw=0.6, ls=":")
        ax.set_ylabel("|e_xy| [m]")
        ax.set_title(controller_label(c))
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(plt, fig, path)


def _estimate_panel(ax: Any, traces: list[VehicleTrace], k: int) -> None:
    for tr in traces:
        if "d_hat" not in tr.extra:
            continue
        line, = ax.plot(tr.t, tr.extra["d_hat"][:, k], lw=0.9, label=f"D̂ {tr.name}")
        if "compensation" in tr.extra:
            ax.plot(tr.t, tr.extra["compensation"][:, k], ":", lw=0.9, color=line.get_color(), label=f"D̂ + v {tr.name}")
    tr0 = next(tr for tr in traces if "disturbance" in tr.extra)
    ax.plot(tr0.t, -tr0.extra["disturbance"][:, k], "k--", lw=0.8, label="-disturbance")


def adaptive_estimates(path: Path, runs: Runs) -> Path | None:
    """Adaptive estimates against the true disturbance (Figs. 9-14 insets); None without estimates."""
    with_estimates = [c for c in runs if any("d_hat" in tr.extra for tr in runs[c])]
    if not with_estimates:
        return None
    plt, fig, axes = _figure(len(with_estimates), 2, (11.0, 3.0 * len(with_estimates)))
    for row, c in enumerate(with_estimates):
        for k, axis in enumerate(("north", "east")):
            _estimate_panel(axes[row, k], runs[c], k)
            axes[row, k].set_title(f"{controller_label(c)}: adaptive estimate, {axis}")
            axes[row, k].legend(fontsize=7)
    return _save(plt, fig, path)


def attitude_commands(path: Path, runs: Runs) -> Path:
    """Commanded roll and pitch (Figs. 15-16)."""
    plt, fig, axes = _figure(2, 1, (11.0, 6.0))
    for c, traces in runs.items():
        for tr in traces:
            if "roll_cmd" in tr.extra:
                axes[0, 0].plot(tr.t, tr.extra["roll_cmd"], lw=0.7, label=f"{c} {tr.name}")
                axes[1, 0].plot(tr.t, tr.extra["pitch_cmd"], lw=0.7, label=f"{c} {tr.name}")
    axes[0, 0].set_ylabel("roll cmd [rad]")
    axes[1, 0].set_ylabel("pitch cmd [rad]")
    axes[1, 0].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=6, ncol=3)
    return _save(plt, fig, path)


def formation_errors(path: Path, mission_name: str, runs: Runs) -> Path:
    """Formation distance errors of every follower to its leader (Fig. 19)."""
    plt, fig, axes = _figure(1, 1, (11.0, 4.0))
    for c, traces in runs.items():
        by_name = {tr.name: tr for tr in traces}
        for tr in traces:
            if tr.follows:
                axes[0, 0].plot(tr.t, offset_errors(by_name[tr.follows], tr), lw=0.8,
                                label=f"{c} {tr.follows}-{tr.name}")
    axes[0, 0].set_ylabel("|offset - desired| [m]")
    axes[0, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(f"{mission_name}: formation distance errors")
    axes[0, 0].legend(fontsize=7, ncol=3)
    return _save(plt, fig, path)


def write_plots(out_dir: Path, mission_name: str, runs: Runs, onset_s: float) -> list[Path]:
    """Figures 4-20 equivalents; returns the files written."""
    written = [xy_paths(out_dir / "xy_paths.png", runs)]
    written += [tracking(out_dir / f"tracking_{c}.png", c, traces) for c, traces in runs.items()]
    written.append(errors(out_dir / "errors.png", runs, onset_s))
    estimates = adaptive_estimates(out_dir / "adaptive_estimates.png", runs)
    if estimates is not None:
        written.append(estimates)
    written.append(attitude_commands(out_dir / "attitude_cmd.png", runs))
    written.append(formation_errors(out_dir / "formation.png", mission_name, runs))
    return written
