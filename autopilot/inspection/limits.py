"""Bounds on what an inspection mission may ask the planner for, and on the files it reads.

A park of a million rows, or a GeoJSON of a million nested brackets, would make ``mission check``
plan (or parse) for hours; these bounds turn them into one-line errors instead.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from autopilot.config import ConfigError

MAX_DATA_FILE_BYTES = 8 << 20  # a GeoJSON park or a .plan: 8 MiB (1 000 detailed rows take ~1 MiB)
MAX_ROWS = 1000  # panel rows (parametric, polygons or GeoJSON features): more than any park flown in a day
MAX_PLAN_ITEMS = 10_000  # items of a .plan / rows of a WPL file (QGC itself warns far below)
MAX_WAYPOINTS = 1000  # waypoints the leader flies (after skipping the non-waypoint items)


def read_text(path: Path, key: str) -> str:
    """The text of a data file the mission names, at most ``MAX_DATA_FILE_BYTES``."""
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise ConfigError(f"{key}: no such file {path}") from None
    except OSError as exc:
        raise ConfigError(f"{key}: cannot read {path}: {exc}") from None
    if size > MAX_DATA_FILE_BYTES:
        raise ConfigError(f"{key}: {path} is {size} bytes, more than the limit of {MAX_DATA_FILE_BYTES} (8 MiB)")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{key}: cannot read {path}: {exc}") from None


def load_json(text: str, where: str) -> Any:
    """``json.loads``, with one-line errors for invalid or too deeply nested JSON."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{where}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
    except RecursionError:
        raise ConfigError(f"{where}: JSON nested too deeply") from None


def check_count(count: int, limit: int, where: str, what: str) -> None:
    if count > limit:
        raise ConfigError(f"{where}: {count} {what}, more than the limit of {limit}")
