"""The mission file reference (docs/missions.md), generated from the Mission dataclasses.

``python -m autopilot.mission_reference`` prints the Markdown; ``--write`` replaces the text
between the markers in docs/missions.md.  One table per TOML section with each key's type, unit,
default, allowed range (the ``gt``/``ge``/``lt``/``le``/``choices`` metadata the loader checks) and
a one-line description: the field's ``doc`` metadata, else its comment in the source, else
``DOCS`` below.  Units come from the ``unit`` metadata, else the key's suffix (``_m``, ``_s``, ...).
tests/test_mission_reference.py keeps docs/missions.md equal to this output.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import inspect
import io
import math
import re
import tokenize
import types
import typing
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from .control.params import GAIN_SETS, AxisGains, GainSet
from .mission import Mission

BEGIN = "<!-- BEGIN GENERATED REFERENCE (python -m autopilot.mission_reference --write) -->"
END = "<!-- END GENERATED REFERENCE -->"
DOC_PATH = Path(__file__).resolve().parents[1] / "docs" / "missions.md"

SUFFIX_UNITS = (("_mps2", "m/s²"), ("_radps", "rad/s"), ("_mps", "m/s"), ("_per_s", "1/s"), ("_hz", "Hz"),
                ("_deg", "deg"), ("_rad", "rad"), ("_m", "m"), ("_s", "s"))
# Units of keys without a unit suffix (metadata "unit" takes precedence).
UNITS = {"QuadParams.mass": "kg", "QuadParams.arm_length": "m", "QuadParams.rotor_inertia": "kg m²",
         "QuadParams.inertia_x": "kg m²", "QuadParams.inertia_y": "kg m²", "QuadParams.inertia_z": "kg m²",
         "QuadParams.gravity": "m/s²", "QuadParams.yaw_moment_per_thrust": "m",
         "QuadParams.rotor_thrust_coefficient": "N s²", "ThrustLimits.tilt_max": "rad",
         "UgvParams.point_offset": "m", "UgvParams.speed_max": "m/s", "UgvParams.yaw_rate_max": "rad/s",
         "FormationGains.tau": "s", "PidGains.xy_vel_max": "m/s", "PidGains.z_vel_max": "m/s",
         "PidGains.integrator_limit": "m/s²", "PidGains.xy_p": "1/s", "PidGains.z_p": "1/s",
         "DisturbanceConfig.sine_rate_radps": "rad/s", "UgvGains.l_x": "m/s", "UgvGains.l_y": "m/s"}
# Descriptions of fields without a "doc" metadata entry (before their source comment, if any).
DOCS = {
    "Mission.name": "shown in reports", "Mission.duration_s": "time flown (an inspection mission: default its "
    "plan's duration + 2 s)", "Mission.seed": "random seed of the gusts",
    "ControllerConfig.gains": "gain set: `paper` (the paper's Table 2) or `tuned` (for a 100 Hz companion)",
    "TrajectoryConfig.kind": "the leader's reference: climbing spiral, fixed hover point or waypoint path",
    "TrajectoryConfig.start_ned_m": "spiral centre start / hover point / first waypoint (NED)",
    "TrajectoryConfig.radius_rate_mps": "spiral: growth of the radius", "TrajectoryConfig.angular_rate_radps":
    "spiral: angular rate about the centre", "TrajectoryConfig.climb_rate_mps": "spiral: climb rate (up)",
    "TrajectoryConfig.yaw_rad": "spiral and hover: heading at t = 0 (waypoints fly heading 0, north)",
    "TrajectoryConfig.yaw_rate_radps": "spiral: heading rate", "TrajectoryConfig.waypoints_ned_m":
    "waypoints: the points after start_ned_m (NED), at least one", "TrajectoryConfig.speed_mps":
    "waypoints: peak speed of each segment; a segment takes length x 1.875 / speed_mps",
    "VehicleConfig.name": "letters, digits, '-' or '_'; unique", "VehicleConfig.type": "quadrotor or ground rover",
    "VehicleConfig.start_yaw_rad": "heading at the start", "ReportConfig.at_s": "times of the report's snapshots",
    "ReportConfig.settle_band_m": "settling band of the report's settle times",
    "FlyConfig.finish": "what the vehicles do at the end", "PlantConfig.a_scale": "plant's a1..a5 x this",
    "PlantConfig.b_scale": "plant's b1..b3 x this", "DisturbanceConfig.onset_s": "start of the paper disturbance",
    "DisturbanceConfig.ramp_s": "ramp-in of the step", "DisturbanceConfig.step_mps2": "step on north and east",
    "DisturbanceConfig.sine_amplitude_mps2": "sine on north and east", "DisturbanceConfig.sine_rate_radps":
    "sine frequency", "DisturbanceConfig.gust": "Dryden turbulence (`[disturbance.gust]`); none: no gusts",
    "GustConfig.sigma_mps": "turbulence intensity", "GustConfig.length_scale_m": "Dryden length scale",
    "GustConfig.airspeed_mps": "airspeed of the Dryden filter", "GustConfig.drag_per_s": "gust velocity to "
    "acceleration (linear drag)", "FormationGains.tau": "formation governor time constants (N, E, D)",
    "FormationGains.eta1": "formation governor gain eta1 (N, E, D)", "FormationGains.eta2":
    "formation governor gain eta2 (N, E, D)", "QuadParams.thrust_to_weight": "maximum thrust / weight",
    "QuadParams.yaw_moment_per_thrust": "rotor yaw moment per unit thrust", "QuadParams.rotor_thrust_coefficient":
    "thrust per (rad/s)² of a rotor", "ThrustLimits.tilt_max": "largest commanded tilt, in (0, pi/2) "
    "(MPC_TILTMAX_AIR)", "ThrustLimits.thrust_max_normalized": "MPC_THR_MAX; need 0 < thrust_min < thrust_max <= 1",
"UgvParams.speed_max":
    "rover speed limit", "InspectionConfig.height_above_panels_m": "quads' height above the panel tops",
    "InspectionConfig.ground_speed_mps": "the formation's speed along the rows",
    "InspectionConfig.min_separation_m": "closest two vehicles may come (mission check)",
    "InspectionConfig.trenches": "cable trenches the rover drives", "GeofenceConfig.max_altitude_m":
    "ceiling above the origin", "GeofenceConfig.latlon": "inclusion polygon [lat, lon] (deg)",
    "GeofenceConfig.ned_m": "inclusion polygon [north, east]", "TrenchConfig.name": "the trench's name",
    "TrenchConfig.latlon": "polyline [lat, lon] (deg)", "TrenchConfig.ned_m": "polyline [north, east]",
    "ParkConfig.rows": "number of parametric rows", "ParkConfig.row_length_m": "parametric row length",
    "ParkConfig.tilt_deg": "panel tilt", "ParkConfig.polygons": "rows as outlines (`[[inspection.park.polygons]]`)",
    "GeodeticOrigin.lat_deg": "latitude of the NED origin", "GeodeticOrigin.lon_deg": "longitude of the NED origin",
    "FormationShape.shape": "the quads' formation", "VehicleLimits.quad_speed_mps": "quads' largest speed",
    "VehicleLimits.quad_accel_mps2": "quads' largest acceleration", "VehicleLimits.quad_yaw_rate_radps":
    "quads' largest yaw rate", "VehicleLimits.rover_speed_mps": "rover's largest speed",
    "VehicleLimits.rover_accel_mps2": "rover's largest acceleration", "VehicleLimits.rover_yaw_rate_radps":
    "rover's largest yaw rate", "PidGains.xy_vel_max": "horizontal velocity limit (MPC_XY_VEL_MAX)",
    "AxisGains.k_e": "sliding surface: error gain", "AxisGains.k_ed": "sliding surface: rate gain (> 0)",
    "AxisGains.k_term": "sliding surface: terminal term gain", "AxisGains.gamma": "terminal exponent, in (0, 1)",
    "AxisGains.kd_sqrt": "super-twisting sig(S)^0.5 gain", "AxisGains.kd_int": "super-twisting integral gain",
    "AxisGains.zeta": "adaptation rate", "AxisGains.guard": "terminal term guard (> 0)",
    "AxisGains.d_min": "projection (47): lower bound of D̂",
    "AxisGains.d_max": "projection (47): upper bound of D̂ (>= d_min)",
    "AxisGains.v_limit": "integral state limit", "UgvGains.k_x": "rover kinematic gain (x)",
    "UgvGains.k_y": "rover kinematic gain (y)", "UgvGains.l_u": "rover dynamic saturation (u)",
    "UgvGains.l_w": "rover dynamic saturation (w)", "UgvGains.k_u": "rover dynamic gain (u)",
    "UgvGains.k_w": "rover dynamic gain (w)", "UgvGains.l_y": "m/s saturation of the kinematic correction (y)",
    "QuadParams.gravity": "NED: down is +g", "UgvParams.point_offset": "\"a\": the controlled point ahead of the "
    "wheel axle (docs/control.md)", "UgvParams.theta": "rover model theta1..theta6 (ref. [52])",
    "PidGains.z_vel_d": "MPC_Z_VEL_D_ACC", "UgvParams.yaw_rate_max": "rover yaw-rate limit on omega_r",
}
RANGES = {"AxisGains.gamma": "(0, 1)", "AxisGains.k_ed": "> 0", "AxisGains.guard": "> 0",
          "ThrustLimits.tilt_max": "(0, pi/2)", "ThrustLimits.thrust_min_normalized": "(0, thrust_max)",
          "ThrustLimits.thrust_max_normalized": "(thrust_min, 1]"}


@dataclasses.dataclass(frozen=True)
class Section:
    header: str  # "[trajectory]", "[[vehicles]]"
    cls: type
    default: Any  # an instance with the defaults, or None (required fields)


def _strip_optional(tp: Any) -> tuple[Any, bool]:
    if get_origin(tp) in (typing.Union, types.UnionType) and type(None) in get_args(tp):
        (inner,) = [a for a in get_args(tp) if a is not type(None)]
        return inner, True
    return tp, False


def _table_type(tp: Any) -> tuple[type | None, bool]:
    """(the dataclass, is an array of tables) of a field's type, or (None, False) for a plain key."""
    inner, _ = _strip_optional(tp)
    if dataclasses.is_dataclass(inner):
        return typing.cast(type, inner), False
    args = get_args(inner)
    if get_origin(inner) is tuple and len(args) == 2 and args[1] is Ellipsis and dataclasses.is_dataclass(args[0]):
        return typing.cast(type, args[0]), True
    return None, False


def sections(cls: type = Mission, prefix: str = "", default: Any = None, array: bool = False) -> list[Section]:
    """The TOML sections of ``cls`` (the mission's top-level keys first), depth first."""
    header = f"[[{prefix}]]" if array else f"[{prefix}]" if prefix else "top level"
    out = [Section(header, cls, default)]
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        sub, is_array = _table_type(hints[f.name])
        if sub is None:
            continue
        sub_default = None if is_array else getattr(default, f.name, None) if default is not None else None
        if sub_default is None and not is_array and f.default is not dataclasses.MISSING:
            sub_default = f.default
        out += sections(sub, f"{prefix}.{f.name}" if prefix else f.name, sub_default, is_array)
    return out


@functools.cache
def _comments(cls: type) -> dict[str, str]:
    """Each field's comment in ``cls``'s source (its line's trailing comment and continuation lines)."""
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):
        return {}
    out: dict[str, str] = {}
    current: str | None = None
    pending: list[str] = []
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.NAME and tok.start[1] == 4 and tok.line[4:].startswith(f"{tok.string}:"):
            current = tok.string
            if pending:
                out[current], pending = " ".join(pending), []
        elif tok.type == tokenize.COMMENT and tok.start[1] >= 4:
            text = tok.string.lstrip("#").strip()
            if text.startswith(("noqa", "---")):
                continue
            whole_line = tok.line.strip().startswith("#")
            if current and (not whole_line or current in out):  # trailing, or continuing a trailing comment
                out[current] = f"{out[current]} {text}" if current in out else text
            else:  # a comment line above the next field
                pending.append(text)
                current = None
    return out


def _type_name(tp: Any) -> str:
    inner, optional = _strip_optional(tp)
    names = {float: "number", int: "integer", bool: "bool", str: "string"}
    origin, args = get_origin(inner), get_args(inner)
    if inner in names:
        text = names[inner]
    elif origin is typing.Literal:
        text = " \\| ".join(f'`"{a}"`' for a in args)
    elif origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        text = f"list of {_type_name(args[0])}"
    elif origin is tuple:
        text = "[" + ", ".join(_type_name(a) for a in args) + "]"
    elif origin is dict:
        text = "table"
    else:
        text = getattr(inner, "__name__", str(inner))
    return f"{text} or none" if optional else text


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else str(v)
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if v is None:
        return "none"
    return str(v)


def _default(f: dataclasses.Field, section: Section) -> str:
    if section.default is not None and not isinstance(section.default, type):
        return f"`{_value(getattr(section.default, f.name))}`"
    if f.default is not dataclasses.MISSING:
        return f"`{_value(f.default)}`"
    if f.default_factory is not dataclasses.MISSING:
        return f"`{_value(f.default_factory())}`" if f.default_factory is not dict else "—"
    return "required"


def _range(cls: type, f: dataclasses.Field) -> str:
    meta = f.metadata
    parts = [f"{sym} {_value(float(meta[key]) if isinstance(meta[key], float) else meta[key])}"
             for key, sym in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤")) if key in meta]
    if "choices" in meta:
        choices = meta["choices"]() if callable(meta["choices"]) else meta["choices"]
        parts.append(", ".join(f"`{c}`" for c in choices))
    return ", ".join(parts) or RANGES.get(f"{cls.__name__}.{f.name}", "")


def unit(cls: type, f: dataclasses.Field) -> str:
    if "unit" in f.metadata:
        return str(f.metadata["unit"])
    if f"{cls.__name__}.{f.name}" in UNITS:
        return UNITS[f"{cls.__name__}.{f.name}"]
    return next((u for suffix, u in SUFFIX_UNITS if f.name.endswith(suffix)), "")


def doc(cls: type, f: dataclasses.Field) -> str:
    text = f.metadata.get("doc") or DOCS.get(f"{cls.__name__}.{f.name}") or _comments(cls).get(f.name, "")
    return re.sub(r"\s+", " ", str(text)).replace("|", "\\|").strip()


def section_table(section: Section) -> str:
    hints = get_type_hints(section.cls)
    rows = ["| key | type | unit | default | allowed | description |", "| --- | --- | --- | --- | --- | --- |"]
    for f in dataclasses.fields(section.cls):
        if not f.init or f.name == "source":
            continue
        if _table_type(hints[f.name])[0] is not None:
            continue
        rows.append(f"| `{f.name}` | {_type_name(hints[f.name])} | {unit(section.cls, f)} | "
                    f"{_default(f, section)} | {_range(section.cls, f)} | {doc(section.cls, f)} |")
    return "\n".join(rows)


def _gain_sections() -> list[Section]:
    """``[gains]`` overrides fields of the selected gain set (GainSet); its defaults are the set's."""
    out = [s for s in sections(GainSet, "gains", GAIN_SETS["paper"]) if s.cls is not GainSet]
    return [s for s in out if s.cls is not AxisGains or s.header.endswith((".x]", ".roll]"))]


def generate() -> str:
    parts = [BEGIN, "", "### Reference (generated)", "",
             "Generated from the Mission dataclasses by `python -m autopilot.mission_reference`; do not edit by hand. "
             "Every number is finite and of magnitude at most 1e9. A key of type `... or none` may be omitted "
             "(none: the meaning its description gives). `[[...]]` is a TOML array of tables.", ""]
    for section in sections():
        if section.cls is GainSet or not section_table(section).count("\n") > 1:
            continue
        parts += [f"#### `{section.header}`" if section.header != "top level" else "#### Top-level keys", "",
                  section_table(section), ""]
    parts += ["#### `[gains]` overrides", "",
              "`[gains]` overrides fields of the gain set the mission flies (`[controller] gains`); defaults below "
              "are the `paper` set's. `[gains.position.x]`, `.y`, `.z` and `[gains.attitude.roll]`, `.pitch`, "
              "`.yaw` take the keys of `[gains.position.x]` (their values differ per axis and per set: "
              "`autopilot/control/params.py`).", ""]
    for section in _gain_sections():
        if section_table(section).count("\n") < 2:
            continue
        parts += [f"##### `{section.header}`", "", section_table(section), ""]
    return "\n".join([*parts, END]) + "\n"


def splice(text: str, generated: str) -> str:
    """``text`` with the part between the markers (inclusive) replaced by ``generated``."""
    start, end = text.index(BEGIN), text.index(END) + len(END) + 1
    return text[:start] + generated + text[end:]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m autopilot.mission_reference", description=__doc__.splitlines()[0])
    p.add_argument("--write", action="store_true", help=f"update {DOC_PATH.name} between the markers")
    args = p.parse_args(argv)
    if not args.write:
        print(generate(), end="")
        return 0
    DOC_PATH.write_text(splice(DOC_PATH.read_text(encoding="utf-8"), generate()), encoding="utf-8")
    print(f"wrote {DOC_PATH}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
