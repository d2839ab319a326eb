"""Printed numbers with their units: one place for every table and the live view.

rich reads a lowercase ``[xxx]`` as a style tag and drops it, so every label goes through
:func:`label` (markup-escaped). Errors are printed in millimetres, as README and Table 4 speak.
"""

from __future__ import annotations

import math

from rich.markup import escape

DASH = "—"


def label(name: str, unit: str | None = None) -> str:
    """``name [unit]``, escaped so that rich renders the brackets."""
    return escape(name if unit is None else f"{name} [{unit}]")


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def mm(metres: float | None, digits: int = 1) -> str:
    """A length given in metres, printed in millimetres (no unit: the header carries it)."""
    return f"{metres * 1e3:.{digits}f}" if _finite(metres) else DASH  # type: ignore[operator]


def ms(seconds: float | None) -> str:
    return f"{seconds * 1e3:.0f}" if _finite(seconds) else DASH  # type: ignore[operator]


def fixed(x: float | None, digits: int) -> str:
    return f"{x:.{digits}f}" if _finite(x) else DASH


def percent(ratio: float | None) -> str:
    return f"{ratio:.1%}" if _finite(ratio) else DASH


__all__ = ["DASH", "fixed", "label", "mm", "ms", "percent"]
