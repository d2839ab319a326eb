"""Campaign files (TOML): which missions, which keys to vary and how; one-line errors like missions'.

::

    name = "robustness"
    controllers = ["ansts", "pid"]        # default: each mission's [controller] kind
    seeds = [1, 2]                         # mission seeds (an axis; default: each mission's)
    fail_final_error_m = 0.5               # a run whose final |e_xy| exceeds this failed (did not recover)

    [[scenarios]]                          # one or more; paths relative to the campaign file
    mission = "payload.toml"
    family = "payload"                     # the summary's scenario family (default: the file's stem)
    set = { "plant.mass_scale" = 1.3 }     # fixed overrides of this scenario

    [grid]                                 # every combination of these lists
    "disturbance.step_mps2" = [1.0, 2.0]

    [monte_carlo]                          # `runs` draws of these distributions (rng_seed, draw index)
    runs = 100
    rng_seed = 7
    "plant.a_scale" = { uniform = [1.0, 3.0] }
    "disturbance.onset_s" = { normal = [10.0, 1.0], min = 5.0 }
    "controller.gains" = { choice = ["paper", "tuned"] }
    seed = { integers = [0, 1000000] }
    "vehicles.f1.start_ned_m" = { ring = [3.0, 5.0], center = [-2.0, -2.0, -5.0] }

Keys are dotted mission keys (autopilot.campaign.overrides) or the `formation simulate` options
``simulate.delay_ms`` and ``simulate.compensate_delay``.  ``load_campaign`` checks the file and
each key against the missions (it applies one value of every key and loads the mission), so a
misspelt key fails before any run, naming the campaign key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from autopilot.config import ConfigError
from autopilot.control.registry import controller_names
from autopilot.mission import MissionError

from .overrides import OverrideError, check_path, mission_from_table, read_table

SIMULATE_KEYS = {"simulate.delay_ms": (int, float), "simulate.compensate_delay": (bool,)}
DISTRIBUTIONS = ("uniform", "normal", "choice", "integers", "ring")
TOP_KEYS = ("name", "controllers", "seeds", "fail_final_error_m", "scenarios", "grid", "monte_carlo")
MAX_ROWS = 1_000_000


class CampaignError(ConfigError):
    """An ill-formed campaign file; one line starting with the file name."""


@dataclass(frozen=True)
class Distribution:
    kind: str  # one of DISTRIBUTIONS
    args: tuple[Any, ...]
    low: float = -math.inf  # normal: clipped to [low, high]
    high: float = math.inf
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)  # ring: around this NED point


@dataclass(frozen=True)
class Scenario:
    family: str
    mission: Path
    table: dict[str, Any]  # the mission file's TOML table
    fixed: dict[str, Any]  # `set`: this scenario's own overrides
    vary: dict[str, Distribution] = field(default_factory=dict)  # its own [scenarios.monte_carlo] keys


@dataclass(frozen=True)
class Campaign:
    name: str
    source: Path
    scenarios: tuple[Scenario, ...]
    controllers: tuple[str | None, ...] = (None,)  # None: the mission's own
    seeds: tuple[int | None, ...] = (None,)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    mc_runs: int = 0  # 0: no Monte Carlo (one draw: nothing varies)
    mc_seed: int = 0
    mc_vary: dict[str, Distribution] = field(default_factory=dict)
    fail_final_error_m: float = 0.5


def _err(where: str, msg: str) -> CampaignError:
    return CampaignError(f"{where}: {msg}")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _flatten(table: dict[str, Any], prefix: str, leaf: Any) -> dict[str, Any]:
    """``{"a": {"b": x}}`` -> ``{"a.b": x}`` down to values for which ``leaf(value)`` is true."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict) and not leaf(v):
            out.update(_flatten(v, f"{path}.", leaf))
        else:
            out[path] = v
    return out


def _is_distribution(v: Any) -> bool:
    return isinstance(v, dict) and any(k in DISTRIBUTIONS for k in v)


def _pair(where: str, v: Any) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) == 2 and all(_is_number(x) for x in v)):
        raise CampaignError(f"{where}: expected a list of 2 numbers, got {v!r:.60}")
    return float(v[0]), float(v[1])


def _distribution(where: str, spec: Any) -> Distribution:
    if not _is_distribution(spec):
        raise _err(
            where, f"expected a distribution {{{' | '.join(f'{d} = [...]' for d in DISTRIBUTIONS)}}}, got {spec!r:.60}"
        )
    kind = next(k for k in spec if k in DISTRIBUTIONS)
    extra = set(spec) - {kind, *({"min", "max"} if kind == "normal" else {"center"} if kind == "ring" else set())}
    if extra:
        raise _err(f"{where}.{sorted(extra)[0]}", f"unknown key for a {kind} distribution")
    if kind == "choice":
        if not isinstance(spec[kind], list) or not spec[kind]:
            raise _err(f"{where}.choice", f"expected a non-empty list, got {spec[kind]!r:.60}")
        return Distribution(kind, tuple(spec[kind]))
    lo, hi = _pair(f"{where}.{kind}", spec[kind])
    if kind == "normal":
        if hi < 0:
            raise _err(f"{where}.normal", f"expected [mean, std] with std >= 0, got {spec[kind]!r}")
        low, high = spec.get("min", -math.inf), spec.get("max", math.inf)
        if not (isinstance(low, (int, float)) and isinstance(high, (int, float)) and low <= high):
            raise _err(f"{where}.min", f"expected numbers min <= max, got {low!r}, {high!r}")
        return Distribution(kind, (lo, hi), float(low), float(high))
    if not lo <= hi or (kind == "integers" and (lo != int(lo) or hi != int(hi) or lo >= hi)):
        raise _err(
            f"{where}.{kind}",
            f"expected [low, high] with low {'<' if kind == 'integers' else '<='} high"
            f"{' (integers)' if kind == 'integers' else ''}, got {spec[kind]!r}",
        )
    if kind == "ring":
        center = spec.get("center", [0.0, 0.0, 0.0])
        if not (isinstance(center, list) and len(center) == 3 and all(_is_number(x) for x in center)) or lo < 0:
            raise _err(f"{where}.center", f"expected radii >= 0 and a center [north, east, down], got {center!r:.60}")
        return Distribution(kind, (lo, hi), center=(float(center[0]), float(center[1]), float(center[2])))
    return Distribution(kind, (int(lo), int(hi)) if kind == "integers" else (lo, hi))


def _check_key(where: str, path: str) -> None:
    try:
        check_path(path)
    except OverrideError as exc:
        raise _err(where, str(exc)) from None


def _scenarios(src: Path, raw: Any) -> tuple[Scenario, ...]:
    if not isinstance(raw, list) or not raw or not all(isinstance(s, dict) for s in raw):
        raise _err(f"{src}: scenarios", 'expected one or more [[scenarios]] tables (mission = "...")')
    out = []
    for i, s in enumerate(raw):
        where = f"{src}: scenarios[{i}]"
        unknown = set(s) - {"mission", "family", "set", "monte_carlo"}
        if unknown:
            raise _err(
                f"{where}.{sorted(unknown)[0]}", "unknown key (expected one of: family, mission, monte_carlo, set)"
            )
        if not isinstance(s.get("mission"), str):
            raise _err(f"{where}.mission", f"expected a mission file name, got {s.get('mission')!r:.60}")
        path = (src.parent / s["mission"]) if not Path(s["mission"]).is_absolute() else Path(s["mission"])
        try:
            _, table = read_table(path)
        except MissionError as exc:
            raise _err(f"{where}.mission", str(exc)) from None
        family = s.get("family", path.stem)
        if not isinstance(family, str) or not family:
            raise _err(f"{where}.family", f"expected a non-empty string, got {family!r:.60}")
        fixed = s.get("set", {})
        if not isinstance(fixed, dict):
            raise _err(f"{where}.set", f"expected a table of dotted keys, got {fixed!r:.60}")
        fixed = _flatten(fixed, "", lambda v: False)
        for k in fixed:
            _check_key(f"{where}.set.{k}", k)
        vary_raw = s.get("monte_carlo", {})
        if not isinstance(vary_raw, dict):
            raise _err(f"{where}.monte_carlo", f"expected a table of distributions, got {vary_raw!r:.60}")
        vary = {}
        for k, spec in _flatten(vary_raw, "", _is_distribution).items():
            _check_key(f"{where}.monte_carlo.{k}", k)
            vary[k] = _distribution(f"{where}.monte_carlo.{k}", spec)
        out.append(Scenario(family, path, table, fixed, vary))
    return tuple(out)


def _axis_list(where: str, v: Any, kind: type) -> tuple[Any, ...]:
    if not isinstance(v, list) or not v or not all(isinstance(x, kind) and not isinstance(x, bool) for x in v):
        raise _err(where, f"expected a non-empty list of {kind.__name__}s, got {v!r:.60}")
    return tuple(v)


def _monte_carlo(src: Path, raw: Any) -> tuple[int, int, dict[str, Distribution]]:
    if not isinstance(raw, dict):
        raise _err(f"{src}: monte_carlo", f"expected a table, got {raw!r:.60}")
    runs, seed = raw.get("runs"), raw.get("rng_seed", 0)
    if not isinstance(runs, int) or isinstance(runs, bool) or not 1 <= runs <= MAX_ROWS:
        raise _err(f"{src}: monte_carlo.runs", f"expected an integer in 1..{MAX_ROWS}, got {runs!r:.60}")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise _err(f"{src}: monte_carlo.rng_seed", f"expected an integer >= 0, got {seed!r:.60}")
    vary_raw = _flatten({k: v for k, v in raw.items() if k not in ("runs", "rng_seed")}, "", _is_distribution)
    vary = {}
    for k, spec in vary_raw.items():
        _check_key(f"{src}: monte_carlo.{k}", k)
        vary[k] = _distribution(f"{src}: monte_carlo.{k}", spec)
    return runs, seed, vary


def _parse(src: Path, doc: dict[str, Any]) -> Campaign:
    unknown = set(doc) - set(TOP_KEYS)
    if unknown:
        raise _err(f"{src}: {sorted(unknown)[0]}", f"unknown key (expected one of: {', '.join(sorted(TOP_KEYS))})")
    name = doc.get("name", src.stem)
    if not isinstance(name, str) or not name.replace("-", "").replace("_", "").isalnum():
        raise _err(f"{src}: name", f"expected letters, digits, '-' or '_', got {name!r:.60}")
    controllers: tuple[str | None, ...] = (None,)
    if "controllers" in doc:
        controllers = _axis_list(f"{src}: controllers", doc["controllers"], str)
        for c in controllers:
            if c not in controller_names():
                raise _err(
                    f"{src}: controllers", f"unknown controller {c!r} (expected: {', '.join(controller_names())})"
                )
    seeds: tuple[int | None, ...] = (None,)
    if "seeds" in doc:
        seeds = _axis_list(f"{src}: seeds", doc["seeds"], int)
        if any(s < 0 for s in seeds):  # type: ignore[operator]
            raise _err(f"{src}: seeds", "expected integers >= 0")
    grid_raw = doc.get("grid", {})
    if not isinstance(grid_raw, dict):
        raise _err(f"{src}: grid", f"expected a table of dotted keys -> lists, got {grid_raw!r:.60}")
    grid = _flatten(grid_raw, "", lambda v: False)
    for k, values in grid.items():
        _check_key(f"{src}: grid.{k}", k)
        if not isinstance(values, list) or not values:
            raise _err(f"{src}: grid.{k}", f"expected a non-empty list of values, got {values!r:.60}")
    runs, mc_seed, vary = _monte_carlo(src, doc["monte_carlo"]) if "monte_carlo" in doc else (0, 0, {})
    both = set(grid) & set(vary)
    if both:
        raise _err(f"{src}: monte_carlo.{sorted(both)[0]}", "is a [grid] axis too")
    scenarios = _scenarios(src, doc.get("scenarios"))
    for i, sc in enumerate(scenarios):
        if sc.vary and not runs:
            raise _err(f"{src}: scenarios[{i}].monte_carlo", "needs a [monte_carlo] table with runs = N")
    fail = doc.get("fail_final_error_m", 0.5)
    if not _is_number(fail) or fail <= 0:
        raise _err(f"{src}: fail_final_error_m", f"expected a number > 0, got {fail!r:.60}")
    return Campaign(name, src, scenarios, controllers, seeds, grid, runs, mc_seed, vary, float(fail))


def split_simulate(overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(mission keys, ``simulate.*`` options) of a row's overrides."""
    mission = {k: v for k, v in overrides.items() if not k.startswith("simulate.")}
    options = {k.removeprefix("simulate."): v for k, v in overrides.items() if k.startswith("simulate.")}
    return mission, options


def _check_simulate_option(where: str, key: str, value: Any) -> None:
    if key not in SIMULATE_KEYS:
        raise _err(where, f"unknown simulate option (expected one of: {', '.join(SIMULATE_KEYS)})")
    if key == "simulate.compensate_delay" and not isinstance(value, bool):
        raise _err(where, f"expected true or false, got {value!r:.60}")
    if key == "simulate.delay_ms" and not (_is_number(value) and 0.0 <= value <= 1000.0):
        raise _err(where, f"expected a delay in 0..1000 ms, got {value!r:.60}")


def check_keys(campaign: Campaign, samples: list[tuple[str, str, Any]]) -> None:
    """Load every scenario's mission with each (section, key, value) sample on its own: a one-line error
    naming the campaign key if the mission refuses it."""
    from .rows import sample_values  # rows imports this module

    src = campaign.source
    for i, s in enumerate(campaign.scenarios):
        mission_keys, _ = split_simulate(s.fixed)
        checks = [(f"scenarios[{i}].set", k, v) for k, v in s.fixed.items()] + samples
        checks += [
            (f"scenarios[{i}].monte_carlo", k, v) for k, v in sample_values(campaign, 0, s).items() if k in s.vary
        ]
        for section, key, value in checks:
            where = f"{src}: {section}.{key}"
            if key.startswith("simulate."):
                _check_simulate_option(where, key, value)
                continue
            try:
                mission_from_table(s.table, {**mission_keys, key: value}, str(s.mission))
            except MissionError as exc:
                raise _err(where, str(exc)) from None


def load_campaign(path: str | Path) -> Campaign:
    """Parse and check a campaign file (its missions and every key included)."""
    from .rows import sample_values  # rows imports this module

    src = Path(path)
    try:
        doc = tomllib.loads(src.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CampaignError(f"{src}: no such campaign file") from None
    except IsADirectoryError:
        raise CampaignError(f"{src}: is a directory, expected a campaign file (.toml)") from None
    except UnicodeDecodeError:
        raise CampaignError(f"{src}: not a text file (expected TOML in UTF-8)") from None
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{src}: invalid TOML: {exc}") from None
    campaign = _parse(src, doc)
    samples = [("grid", k, v) for k, values in campaign.grid.items() for v in values]
    samples += [("monte_carlo", k, v) for k, v in sample_values(campaign, 0).items()]
    check_keys(campaign, samples)
    return campaign
