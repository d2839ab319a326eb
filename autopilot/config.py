"""Typed loading of TOML tables into frozen dataclasses, with one-line errors.

``load_dataclass(cls, table, where)`` builds ``cls`` from a TOML table: every key must be a field
(unknown keys are errors), every required field present, every value of the annotated type (an
int is accepted for a float; tuples have fixed length), and range constraints given as field
metadata (``ge``, ``gt``, ``le``, ``lt``, ``choices``) hold.  Every number is finite and of
magnitude at most ``MAX_MAGNITUDE`` (integers: ``MAX_INT``).  Errors are ``ConfigError`` with a
message ``"<where>.<key>: expected <what>, got <value>"``; the caller prefixes the file name.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, get_args, get_origin, get_type_hints

from .errors import UserError

# Every number of a configuration file: finite and at most this large.  No quantity of ours comes
# near it (positions in m, gains, rates); products of a few such numbers stay far from overflow.
MAX_MAGNITUDE = 1.0e9
MAX_INT = 2**53  # integers (seed, counts): exactly representable as a float


class ConfigError(UserError):
    """A user error in a configuration file; the message is one line."""


def _describe(tp: Any) -> str:
    origin = get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_describe(args[0])}s"
        return f"a list of {len(args)} {_describe(args[0])}s"
    if origin in (list,):
        return f"a list of {_describe(get_args(tp)[0])}s"
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if dataclasses.is_dataclass(tp):
        return "a table"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in get_args(tp) if a is not type(None))
    return str(tp)


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _convert_union(tp: Any, value: Any, where: str) -> Any:
    args = get_args(tp)
    if value is None and type(None) in args:
        return None
    options = [arg for arg in args if arg is not type(None)]
    if len(options) == 1:  # "X or nothing": X's own, precise error
        return _convert(options[0], value, where)
    for arg in options:
        try:
            return _convert(arg, value, where)
        except ConfigError:
            continue
    raise ConfigError(f"{where}: expected {_describe(tp)}, got {_show(value)}")


def _convert_float(tp: Any, value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {_show(value)}")
    if isinstance(value, int) and abs(value) > MAX_MAGNITUDE:  # float() of a huge int overflows
        raise ConfigError(f"{where}: expected a number of magnitude <= {MAX_MAGNITUDE:g}, got {_show(value)}")
    out = float(value)
    if not math.isfinite(out):
        raise ConfigError(f"{where}: expected a finite number, got {_show(value)}")
    if abs(out) > MAX_MAGNITUDE:
        raise ConfigError(f"{where}: expected a number of magnitude <= {MAX_MAGNITUDE:g}, got {_show(value)}")
    return out


def _convert_int(tp: Any, value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{where}: expected an integer, got {_show(value)}")
    if abs(value) > MAX_INT:
        raise ConfigError(f"{where}: expected an integer of magnitude <= 2**53, got {_show(value)}")
    return value


def _convert_bool(tp: Any, value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"{where}: expected true or false, got {_show(value)}")
    return value


def _convert_str(tp: Any, value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{where}: expected a string, got {_show(value)}")
    return value


def _convert_literal(tp: Any, value: Any, where: str) -> Any:
    if value not in get_args(tp):
        raise ConfigError(f"{where}: expected {_describe(tp)}, got {_show(value)}")
    return value


def _convert_tuple(tp: Any, value: Any, where: str) -> tuple:
    args = get_args(tp)
    if not isinstance(value, list):
        raise ConfigError(f"{where}: expected {_describe(tp)}, got {_show(value)}")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
    if len(value) != len(args):
        raise ConfigError(f"{where}: expected {_describe(tp)}, got {len(value)} values")
    return tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))


def _convert_list(tp: Any, value: Any, where: str) -> list:
    (arg,) = get_args(tp)
    if not isinstance(value, list):
        raise ConfigError(f"{where}: expected {_describe(tp)}, got {_show(value)}")
    return [_convert(arg, v, f"{where}[{i}]") for i, v in enumerate(value)]


def _convert_table(tp: Any, value: Any, where: str) -> Any:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a table, got {_show(value)}")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return load_dataclass(tp, value, where)
    return value  # a raw table (dict), checked later by whoever interprets it


_SCALAR_CONVERTERS = {float: _convert_float, int: _convert_int, bool: _convert_bool, str: _convert_str}
_GENERIC_CONVERTERS = {typing.Union: _convert_union, types.UnionType: _convert_union, typing.Literal: _convert_literal,
                       tuple: _convert_tuple, list: _convert_list, dict: _convert_table}


def _converter(tp: Any) -> Any:
    """The ``_convert_*`` function for annotation ``tp``, or None for an unsupported type."""
    if tp in _SCALAR_CONVERTERS:
        return _SCALAR_CONVERTERS[tp]
    if dataclasses.is_dataclass(tp):
        return _convert_table
    return _GENERIC_CONVERTERS.get(get_origin(tp))


def _convert(tp: Any, value: Any, where: str) -> Any:
    """``value`` (from TOML) as annotation ``tp``; ConfigError naming ``where`` if it is not one."""
    convert = _converter(tp)
    if convert is None:
        raise TypeError(f"unsupported field type {tp!r} at {where}")  # a bug in our schema, not user input
    return convert(tp, value, where)


def _check_choice(f: dataclasses.Field, value: Any, where: str) -> None:
    """``choices`` metadata: the allowed values, or a function returning them (read at load time)."""
    choices = f.metadata["choices"]
    allowed = tuple(choices() if callable(choices) else choices)
    if value not in allowed:
        raise ConfigError(f"{where}: expected one of {', '.join(repr(c) for c in allowed)}, got {_show(value)}")


def _check_range(f: dataclasses.Field, value: Any, where: str) -> None:
    meta = f.metadata
    if value is None:
        return
    if "choices" in meta:
        _check_choice(f, value, where)
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        if "gt" in meta and not v > meta["gt"]:
            raise ConfigError(f"{where}: expected a value > {meta['gt']}, got {_show(value)}")
        if "ge" in meta and not v >= meta["ge"]:
            raise ConfigError(f"{where}: expected a value >= {meta['ge']}, got {_show(value)}")
        if "lt" in meta and not v < meta["lt"]:
            raise ConfigError(f"{where}: expected a value < {meta['lt']}, got {_show(value)}")
        if "le" in meta and not v <= meta["le"]:
            raise ConfigError(f"{where}: expected a value <= {meta['le']}, got {_show(value)}")


def _check_known_keys(fields: dict[str, dataclasses.Field], table: dict, prefix: str) -> None:
    for key in table:
        if key not in fields:
            allowed = ", ".join(sorted(fields))
            raise ConfigError(f"{prefix}{key}: unknown key (expected one of: {allowed})")


def _field_value(f: dataclasses.Field, tp: Any, value: Any, where: str, base: Any) -> Any:
    """The checked value of field ``f`` given in the table (a sub-table is merged into ``base``'s)."""
    sub_base = getattr(base, f.name) if base is not None else None
    if isinstance(tp, type) and dataclasses.is_dataclass(tp) and isinstance(value, dict) and sub_base is not None:
        out = load_dataclass(tp, value, where, sub_base)
    else:
        out = _convert(tp, value, where)
    _check_range(f, out, where)
    return out


def load_dataclass(cls: type, table: dict, where: str = "", base: Any = None) -> Any:
    """Build ``cls`` from ``table``; fields absent from the table come from ``base`` or defaults."""
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    prefix = f"{where}." if where else ""
    _check_known_keys(fields, table, prefix)
    kwargs = {}
    for name, f in fields.items():
        key_where = f"{prefix}{name}"
        if name in table:
            kwargs[name] = _field_value(f, hints[name], table[name], key_where, base)
        elif base is not None:
            kwargs[name] = getattr(base, name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{key_where}: missing required key ({_describe(hints[name])})")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(f"{where or cls.__name__}: {exc}") from None
