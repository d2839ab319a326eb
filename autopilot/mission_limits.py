"""Bounds that keep a mission file from crashing or hanging ``simulate``, ``mission check`` and ``fly``.

``autopilot.mission`` calls these while it loads a file: ``check_text`` on the raw text (size),
``check_table`` on the parsed TOML (nesting depth, list lengths) before any of it is converted,
and ``check_mission`` on the loaded ``Mission`` (follower chains, the airframe against its thrust
limits, the rover model, and the memory the arrays of a run would take).  Each raises
``ConfigError`` with a one-line message naming the key; the caller prefixes the file name.
The numbers and why they are what they are: docs/missions.md ("Bounds"), docs/safety.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .config import ConfigError

if TYPE_CHECKING:
    from .mission import Mission

MAX_FILE_BYTES = 1 << 20  # 1 MiB: the shipped missions are < 5 kB; bounds every list a file can hold
MAX_DEPTH = 12  # nested tables/arrays: the deepest key we read (inspection.park.polygons[i].latlon[j][k]) is 6
MAX_VEHICLES = 64  # the fleet size `formation bench loop --max-vehicles` scales to
MAX_CHAIN = 8  # leader -> follower -> follower ...: each link adds its own tracking error and link delay
MAX_WAYPOINTS = 1000  # trajectory.waypoints_ned_m
MAX_REPORT_TIMES = 100  # report.at_s: rows of the error table
MAX_DURATION_S = 1800.0  # 30 min: a multirotor's endurance; 1 quad at 1 kHz needs ~300 MiB of arrays
MEMORY_BUDGET_BYTES = 512 << 20  # the arrays a run allocates up front (below); well under 1 GB

# Bytes per simulated second of the arrays ``simulate`` sizes by the duration (autopilot.inprocess,
# formation_loop): a leader's reference table (REF_N = 12 float64 at the loop rate, up to 1 kHz),
# every quad's disturbance table (3 float64 at the 1 kHz physics rate), the rovers' wheel-slip
# table (at least one), and every vehicle's 100 Hz log row (L_N = 38 float64).
_LEADER_BYTES_PER_HZ_S = 12 * 8
_QUAD_BYTES_PER_S = 1000 * 3 * 8
_ROVER_BYTES_PER_S = 1000 * 3 * 8
_LOG_BYTES_PER_S = 100 * 38 * 8
_TIME_BYTES_PER_S = 1000 * 8


class _Scan:
    """Nesting of brackets and dotted keys in TOML text, outside strings and comments (one pass)."""

    def __init__(self) -> None:
        self.stack: list[str] = []
        self.in_key = True  # at the start of a line: a key or a [header]
        self.dots = 0
        self.line = 1

    def _deeper(self, ch: str) -> None:
        self.stack.append(ch)
        if len(self.stack) > MAX_DEPTH:
            raise ConfigError(f"line {self.line}: nested more than {MAX_DEPTH} tables or arrays deep")
        self.in_key = ch == "{" or (ch == "[" and self.in_key)
        self.dots = 0

    def char(self, ch: str) -> None:
        if ch in "[{":
            self._deeper(ch)
        elif ch in "]}":
            if self.stack:
                self.stack.pop()
        elif ch == "=":
            self.in_key = False
        elif ch == "," and self.stack and self.stack[-1] == "{":
            self.in_key, self.dots = True, 0
        elif ch == "\n":
            self.line += 1
            if not self.stack:
                self.in_key, self.dots = True, 0
        elif ch == "." and self.in_key:
            self.dots += 1
            if self.dots >= MAX_DEPTH:  # tomllib's time and memory grow with the square of a dotted key
                raise ConfigError(f"line {self.line}: a dotted key more than {MAX_DEPTH} levels deep")


def _scan(text: str) -> None:
    scan, quote, i, n = _Scan(), "", 0, len(text)
    while i < n:
        ch = text[i]
        if quote:
            if ch == "\\" and quote == '"':
                i += 1
            elif ch == quote:
                quote = ""
            elif ch == "\n":
                scan.line += 1
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            end = text.find("\n", i)
            i = n if end < 0 else end
            continue
        else:
            scan.char(ch)
        i += 1


def check_text(text: str) -> None:
    """The file's size and nesting, before parsing: tomllib recurses into nested arrays and inline
    tables, and its time and memory grow with the square of a dotted key's length."""
    size = len(text.encode("utf-8", errors="replace")) if len(text) > MAX_FILE_BYTES // 4 else len(text)
    if size > MAX_FILE_BYTES:
        raise ConfigError(f"the file is {size} bytes, more than the limit of {MAX_FILE_BYTES} (1 MiB)")
    _scan(text)


def _too_deep(value: Any) -> str | None:
    """The path of the first value nested deeper than ``MAX_DEPTH`` (iterative: no recursion)."""
    stack: list[tuple[Any, str, int]] = [(value, "", 0)]
    while stack:
        item, path, depth = stack.pop()
        if depth > MAX_DEPTH:
            return path or "(top level)"
        if isinstance(item, dict):
            stack.extend((v, f"{path}.{k}" if path else str(k), depth + 1) for k, v in item.items())
        elif isinstance(item, list):
            stack.extend((v, f"{path}[{i}]", depth + 1) for i, v in enumerate(item))
    return None


def check_table(table: dict[str, Any]) -> None:
    """The parsed TOML: nesting depth and the lengths of the lists the loader converts one by one."""
    deep = _too_deep(table)
    if deep is not None:
        head = deep if len(deep) <= 60 else deep[:57] + "..."
        raise ConfigError(f"{head}: nested more than {MAX_DEPTH} tables or arrays deep")
    vehicles = table.get("vehicles")
    if isinstance(vehicles, list) and len(vehicles) > MAX_VEHICLES:
        raise ConfigError(f"vehicles: {len(vehicles)} vehicles, more than the limit of {MAX_VEHICLES}")
    trajectory = table.get("trajectory")
    waypoints = trajectory.get("waypoints_ned_m") if isinstance(trajectory, dict) else None
    if isinstance(waypoints, list) and len(waypoints) > MAX_WAYPOINTS:
        raise ConfigError(f"trajectory.waypoints_ned_m: {len(waypoints)} waypoints, more than the limit of "
                          f"{MAX_WAYPOINTS}")
    report = table.get("report")
    at_s = report.get("at_s") if isinstance(report, dict) else None
    if isinstance(at_s, list) and len(at_s) > MAX_REPORT_TIMES:
        raise ConfigError(f"report.at_s: {len(at_s)} times, more than the limit of {MAX_REPORT_TIMES}")


def _check_chains(m: Mission) -> None:
    """How many leaders above each follower (the follow relation is acyclic by now)."""
    follow = {v.name: v.follow for v in m.vehicles}
    for i, v in enumerate(m.vehicles):
        depth, name = 0, v.name
        while follow.get(name) is not None and depth <= MAX_CHAIN:
            name, depth = follow[name], depth + 1  # type: ignore[assignment]
        if depth > MAX_CHAIN:
            raise ConfigError(f"vehicles[{i}].follow: {v.name!r} is more than {MAX_CHAIN} followers down a chain "
                              f"(limit {MAX_CHAIN}); let it follow a vehicle higher up")


def _check_airframe(m: Mission) -> None:
    """Thrust: the usable maximum lifts the quad with margin, and the minimum lets it descend."""
    quad, limits = m.airframe, m.limits
    usable = quad.thrust_to_weight * limits.thrust_max_normalized  # max_total_thrust x THR_MAX / weight
    if usable < 1.2:
        raise ConfigError(f"airframe.thrust_to_weight: {quad.thrust_to_weight:g} x limits.thrust_max_normalized "
                          f"{limits.thrust_max_normalized:g} = {usable:.3g}; a quad needs at least 1.2 to climb "
                          "and correct")
    if not limits.thrust_min_normalized < quad.hover_thrust_normalized:
        raise ConfigError(f"limits.thrust_min_normalized: {limits.thrust_min_normalized:g} is not below the hover "
                          f"thrust 1 / airframe.thrust_to_weight = {quad.hover_thrust_normalized:.3g}")
    theta = m.ugv.theta
    for k in (0, 1):  # theta1, theta2 divide the rover's dynamics (71)
        if not theta[k] > 0.0:
            raise ConfigError(f"ugv.theta[{k}]: expected a value > 0 (it divides the rover model), got {theta[k]!r}")


def run_bytes(m: Mission, rate_hz: float = 1000.0) -> float:
    """Bytes of the duration-sized arrays of one ``simulate`` run at companion rate ``rate_hz``."""
    quads = sum(v.type == "quad" for v in m.vehicles)
    rovers = len(m.vehicles) - quads
    leaders = sum(v.follow is None for v in m.vehicles)
    per_s = (leaders * _LEADER_BYTES_PER_HZ_S * rate_hz + quads * _QUAD_BYTES_PER_S
             + max(rovers, 1) * _ROVER_BYTES_PER_S + len(m.vehicles) * _LOG_BYTES_PER_S + _TIME_BYTES_PER_S)
    return m.duration_s * per_s


def check_mission(m: Mission) -> None:
    """The loaded mission: duration, follower chains, airframe and rover model, memory of a run."""
    if m.duration_s > MAX_DURATION_S:  # an inspection mission's duration comes from its plan
        raise ConfigError(f"duration_s: {m.duration_s:.6g} s is longer than the limit of {MAX_DURATION_S:g} s")
    _check_chains(m)
    _check_airframe(m)
    need = run_bytes(m)  # at simulate's 1 kHz loop rate (the most): fly's 100 Hz needs less
    if need > MEMORY_BUDGET_BYTES:
        raise ConfigError(f"duration_s: {m.duration_s:.6g} s with {len(m.vehicles)} vehicles needs about "
                          f"{need / 2**20:.0f} MiB of arrays, more than the limit of "
                          f"{MEMORY_BUDGET_BYTES >> 20} MiB; shorten the mission or split the fleet")
