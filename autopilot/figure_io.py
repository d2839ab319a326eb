"""Headless matplotlib figures shared by the run plots and the inspection maps.

``FIGURE_HOOKS`` are called with every figure and its path just before the figure is closed (the
plot tests inspect the matplotlib objects through it); empty in normal runs.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

FIGURE_HOOKS: list[Callable[[Any, Path], None]] = []

ONSET_LABEL = "disturbance onset"
REFERENCE_LABEL = "reference"
REFERENCE_STYLE: dict[str, Any] = {"color": "k", "ls": "--", "lw": 0.7, "alpha": 0.85, "zorder": 4}


def pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path) -> Path:
    """Lay out, write at 110 dpi, hand to the hooks, close."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    for hook in FIGURE_HOOKS:
        hook(fig, path)
    pyplot().close(fig)
    return path


def mark_onset(ax: Any, onset_s: float | None, *, text: bool = True) -> None:
    """The disturbance onset as a labelled vertical line (legend entry and text at the top)."""
    if onset_s is None:
        return
    ax.axvline(onset_s, color="#7f3fbf", lw=0.9, ls="-.", label=ONSET_LABEL, zorder=5)
    if text:
        ax.annotate(ONSET_LABEL, (onset_s, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -3),
                    textcoords="offset points", fontsize=7, color="#7f3fbf", ha="left", va="top")
