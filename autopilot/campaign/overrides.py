"""Mission keys by dotted path: ``--set`` values, overrides of a mission's TOML table, TOML text out.

A path is the mission's keys joined by dots, as a TOML file nests them: ``plant.a_scale``,
``disturbance.gust.sigma_mps``, ``gains.x.zeta``.  An array of tables is entered by index or by the
``name`` of an element: ``vehicles.1.start_ned_m`` and ``vehicles.f1.start_ned_m`` are the same key
in the paper mission.  Missing tables on the way are created (``disturbance.gust.sigma_mps`` on a
mission without gusts adds the gust table), so any key the mission schema knows can be set --
including ones added after this module was written; the mission loader then checks the result as it
checks a file.

``apply_overrides(table, overrides)`` returns a new table; ``dump_toml`` writes a table back as
TOML text that ``tomllib`` reads to the same table (floats by ``repr``, exact), so the overridden
mission goes through ``parse_mission`` and all of its checks.  ``load_mission_with(path, sets)`` is
what `formation simulate --set` calls.
"""

from __future__ import annotations

import copy
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

from autopilot.mission import Mission, MissionError, load_mission, parse_mission

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")
_PATH = re.compile(r"^[A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)*$")


class OverrideError(MissionError):
    """A bad dotted path or ``--set`` value; one line."""


def check_path(path: str) -> list[str]:
    """The keys of a dotted path; ``OverrideError`` if it is not one."""
    if not isinstance(path, str) or not _PATH.match(path):
        raise OverrideError(f"{path!r}: expected a dotted mission key such as plant.a_scale")
    return path.split(".")


def parse_value(text: str) -> Any:
    """A ``--set`` value as a TOML value (``2.5``, ``true``, ``[1, 2, 3]``, ``"pid"``); a bare word that is
    no TOML value is taken as a string (``--set controller.kind=pid``)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if _BARE_KEY.match(text):
            return text
        raise OverrideError(f'{text!r}: expected a TOML value (number, true/false, "string", [list])') from None


def parse_set(item: str) -> tuple[str, Any]:
    """``KEY.PATH=VALUE`` -> (path, value)."""
    path, sep, value = item.partition("=")
    if not sep:
        raise OverrideError(f"--set {item!r}: expected KEY.PATH=VALUE")
    path = path.strip()
    check_path(path)
    return path, parse_value(value.strip())


def _child(node: Any, key: str, path: str, create: bool) -> Any:
    if isinstance(node, list):
        if key.isdigit():
            i = int(key)
            if i >= len(node):
                raise OverrideError(f"{path}: index {i} out of range (the list has {len(node)} entries)")
            return node[i]
        for item in node:
            if isinstance(item, dict) and item.get("name") == key:
                return item
        names = [str(item.get("name")) for item in node if isinstance(item, dict) and "name" in item]
        raise OverrideError(f"{path}: no entry named {key!r}" + (f" (names: {', '.join(names)})" if names else ""))
    if not isinstance(node, dict):
        raise OverrideError(f"{path}: {key!r} is inside a value, not a table")
    if key not in node:
        if not create:
            raise OverrideError(f"{path}: no key {key!r}")
        node[key] = {}
    return node[key]


def set_path(table: dict[str, Any], path: str, value: Any) -> None:
    """Set ``path`` in ``table`` (in place), creating missing tables."""
    keys = check_path(path)
    node: Any = table
    for key in keys[:-1]:
        node = _child(node, key, path, create=True)
    last = keys[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise OverrideError(f"{path}: expected an index into a list of {len(node)} entries")
        node[int(last)] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise OverrideError(f"{path}: {keys[-2]!r} is a value, not a table")


def apply_overrides(table: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``table`` with every ``path: value`` set, in order."""
    out = copy.deepcopy(table)
    for path, value in overrides.items():
        set_path(out, path, copy.deepcopy(value))
    return out


def _key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise OverrideError(f"cannot write {type(v).__name__} {v!r:.40} as TOML")


def dump_toml(table: dict[str, Any]) -> str:
    """``table`` as TOML text, one top-level key per line (tables inline)."""
    return "".join(f"{_key(k)} = {_value(v)}\n" for k, v in table.items())


def format_value(v: Any) -> str:
    """A value as ``--set`` takes it back (``parse_value(format_value(v)) == v``): a word bare, else TOML."""
    if isinstance(v, str) and _BARE_KEY.match(v):
        try:
            tomllib.loads(f"v = {v}")
        except tomllib.TOMLDecodeError:
            return v
    return _value(v)


def read_table(path: str | Path) -> tuple[str, dict[str, Any]]:
    """A mission file's text and TOML table (one-line ``MissionError`` if it does not load)."""
    mission = load_mission(path)  # the file's own errors first, as `simulate` reports them
    text = Path(path).read_text(encoding="utf-8")
    del mission
    return text, tomllib.loads(text)


def mission_from_table(table: dict[str, Any], overrides: dict[str, Any], source: str) -> Mission:
    """The mission of ``table`` with ``overrides``, checked as a file is (errors name ``source``)."""
    return parse_mission(dump_toml(apply_overrides(table, overrides)), source)


def load_mission_with(path: str | Path, sets: list[str] | None) -> Mission:
    """``load_mission(path)`` with ``--set KEY=VALUE`` items applied (none: the file as it is)."""
    if not sets:
        return load_mission(path)
    _, table = read_table(path)
    overrides = dict(parse_set(item) for item in sets)
    return mission_from_table(table, overrides, str(path))
