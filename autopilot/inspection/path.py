"""Planned paths: polylines with curvature-continuous corners, flown on a C2 speed profile.

Geometry: each corner of a waypoint polyline is rounded by a fillet of three pieces: a transition
whose curvature rises from 0 to 1/R with a quintic smoothstep in the arc length ``s`` (a clothoid
with a smooth curvature ramp), an arc of radius R and the mirrored transition; the transitions
each turn a quarter of the corner, the arc half.  Curvature is thus C2 and its rate continuous
along ``s``.  R is the largest radius that fits the neighbouring legs, capped at the one the vehicle
needs to round the corner at cruise speed.  Time: the speed ``s'(t)`` is piecewise constant with
quintic smoothstep transitions on the straights, so ``s'`` and ``s''`` are continuous; a transition
lasts long enough to bound both its acceleration and its jerk (a small speed change is not made
in an instant).  Each fillet is flown at the constant speed that keeps the vehicle and every
formation slot attached to it within the speed, acceleration and yaw-rate limits and the jerk
bound ``accel / JERK_TIME_S``.  Velocity ``T s'``, acceleration
``T s'' + kappa N s'^2``, yaw (the path heading), yaw rate ``kappa s'`` and yaw acceleration
``kappa' s'^2 + kappa s''`` are therefore continuous, and so are the references of slots that turn
with the heading.  Altitude blends between waypoints with the same smoothstep in ``s``.

``plan_path`` builds a ``PlannedPath``, a ``Trajectory`` whose ``evaluate`` is vectorised.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..config import ConfigError
from ..control.formation import rigid_slot
from ..control.trajectory import ReferenceSamples, Trajectory

PLANNING_MARGIN = 0.9  # the planner asks for at most this fraction of each limit
MAX_CORNER_RAD = math.radians(170.0)
MIN_SEGMENT_M = 0.1
COLLINEAR_RAD = 1e-6
SMOOTHSTEP_PEAK = 1.875  # max of d/dx smoothstep5: peak acceleration = 1.875 dv / T
SMOOTHSTEP_JERK_PEAK = 10.0 / math.sqrt(3.0)  # max |d2/dx2 smoothstep5|: peak jerk = 5.77 dv / T^2
JERK_TIME_S = 1.0  # acceleration may build up at most at accel_mps2 per this time
BISECTIONS = 60

_GL_X, _GL_W = np.polynomial.legendre.leggauss(16)
_GL_U = 0.5 * (_GL_X + 1.0)  # nodes on [0, 1]
_GL_W = 0.5 * _GL_W
NO_SLOTS = np.zeros((1, 2))


@dataclass(frozen=True)
class KinematicLimits:
    speed_mps: float
    accel_mps2: float
    yaw_rate_radps: float

    def scaled(self, factor: float) -> KinematicLimits:
        return KinematicLimits(self.speed_mps * factor, self.accel_mps2 * factor, self.yaw_rate_radps * factor)


def _smoothstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Integral, value, first and second derivative of the quintic smoothstep 10x^3 - 15x^4 + 6x^5."""
    x2 = x * x
    return (x2 * x2 * (2.5 - 3.0 * x + x2), x2 * x * (10.0 - 15.0 * x + 6.0 * x2), 30.0 * x2 * (1.0 - x) ** 2,
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x))


def _piece_heading(theta0, kappa0, dkappa, length, sigma):
    """Heading, curvature and curvature rate after ``sigma`` along a piece whose curvature goes
    from ``kappa0`` to ``kappa0 + dkappa`` over ``length`` with a quintic smoothstep."""
    integral, value, slope, _ = _smoothstep(sigma / length)
    return (theta0 + kappa0 * sigma + dkappa * length * integral, kappa0 + dkappa * value, dkappa / length * slope)


def _piece_offset(theta0, kappa0, dkappa, length, sigma) -> np.ndarray:
    """(n, 2) north-east displacement after ``sigma`` along a piece (Gauss-Legendre quadrature)."""
    sigma = np.asarray(sigma, dtype=float)[..., None]
    theta0, kappa0, dkappa, length = (np.asarray(a, dtype=float)[..., None] for a in (theta0, kappa0, dkappa, length))
    theta, _, _ = _piece_heading(theta0, kappa0, dkappa, length, sigma * _GL_U)
    return np.stack([(np.cos(theta) * _GL_W).sum(-1), (np.sin(theta) * _GL_W).sum(-1)], axis=-1) * sigma


def _fillet_pieces(delta: float, radius: float) -> list[tuple[float, float, float]]:
    """(length, curvature at start, curvature change) of the three pieces of a fillet turning ``delta``."""
    kappa = math.copysign(1.0 / radius, delta)
    length = 0.5 * abs(delta) * radius
    return [(length, 0.0, kappa), (length, kappa, 0.0), (length, kappa, -kappa)]


def _pieces_end(pieces) -> np.ndarray:
    """End point of a chain of pieces starting at the origin heading north."""
    p, theta = np.zeros(2), 0.0
    for length, k0, dk in pieces:
        p = p + _piece_offset(theta, k0, dk, length, length)
        theta = float(_piece_heading(theta, k0, dk, length, length)[0])
    return p


def fillet_tangent_length(delta: float) -> float:
    """Distance from a corner's vertex to where its unit-radius fillet leaves the straight."""
    end = _pieces_end(_fillet_pieces(abs(delta), 1.0))
    return float(end[0] - end[1] * math.cos(abs(delta)) / math.sin(abs(delta)))


def fillet_speed(delta: float, radius: float, slots: np.ndarray, limits: KinematicLimits) -> float:
    """Largest constant speed on a fillet keeping the vehicle and its rigid slots within ``limits``
    and their jerk within ``accel_mps2 / JERK_TIME_S``.

    ``slots``: (k, 2) (forward, right) offsets in the vehicle frame, including (0, 0) for itself.
    At unit speed a slot's velocity is (1 - kappa r) T + kappa f N, its acceleration
    a = (-kappa' r - kappa^2 f) T + (kappa + kappa' f - kappa^2 r) N and its jerk da/ds (with
    T' = kappa N, N' = -kappa T); they scale with s'^1, s'^2 and s'^3.  A fillet squeezed by short
    legs is tighter than ``preferred_radius``, and there the jerk bound is the one that binds.
    """
    speed_unit, acc_unit, jerk_unit, kappa_max = 1.0, 0.0, 0.0, 0.0
    f, r = slots[:, 0][None, :], slots[:, 1][None, :]
    for length, k0, dk in _fillet_pieces(delta, radius):
        _, value, slope, curve = _smoothstep(np.linspace(0.0, 1.0, 65)[:, None])
        kappa, rate, rate2 = k0 + dk * value, dk / length * slope, dk / length**2 * curve
        acc_t, acc_n = -rate * r - kappa**2 * f, kappa + rate * f - kappa**2 * r
        jerk_t = -rate2 * r - 2.0 * kappa * rate * f - kappa * acc_n
        jerk_n = rate + rate2 * f - 2.0 * kappa * rate * r + kappa * acc_t
        speed_unit = max(speed_unit, float(np.hypot(1.0 - kappa * r, kappa * f).max()))
        acc_unit = max(acc_unit, float(np.hypot(acc_t, acc_n).max()))
        jerk_unit = max(jerk_unit, float(np.hypot(jerk_t, jerk_n).max()))
        kappa_max = max(kappa_max, float(np.abs(kappa).max()))
    return min(
        limits.speed_mps / speed_unit,
        math.sqrt(limits.accel_mps2 / acc_unit),
        limits.yaw_rate_radps / kappa_max,
        (limits.accel_mps2 / JERK_TIME_S / jerk_unit) ** (1.0 / 3.0),
    )


def preferred_radius(delta: float, speed: float, limits: KinematicLimits) -> float:
    """The radius at which the vehicle itself rounds a corner of ``delta`` at ``speed``."""
    jerk = limits.accel_mps2 / JERK_TIME_S  # peak of kappa' s'^3 = 1.875 * 2 s'^3 / (R^2 |delta|)
    return max(speed / limits.yaw_rate_radps, speed * speed / limits.accel_mps2,
               math.sqrt(2.0 * SMOOTHSTEP_PEAK * speed**3 / (jerk * abs(delta))))


@dataclass(frozen=True, eq=False)
class PlannedPath(Trajectory):
    """A planned path (see the module docstring); held at its end point after ``duration``."""

    waypoints: np.ndarray  # (n, 3) NED polyline it was planned through
    seg_s0: np.ndarray  # (m,) arc length at each geometric piece's start
    seg_p0: np.ndarray  # (m, 2) north, east at each piece's start
    seg_theta0: np.ndarray  # (m,) heading at each piece's start, unwrapped
    seg_kappa0: np.ndarray  # (m,) curvature at each piece's start, 1/m (positive: turning right)
    seg_dkappa: np.ndarray  # (m,) curvature change over each piece (smoothstep in s), 1/m
    seg_length: np.ndarray  # (m,) length of each piece
    knot_s: np.ndarray  # (n,) arc length at which the path passes each waypoint
    knot_down: np.ndarray  # (n,) down at each waypoint
    phase_t0: np.ndarray  # (q,) start time of each speed phase
    phase_s0: np.ndarray  # (q,) arc length at each phase start
    phase_v0: np.ndarray  # (q,) speed at each phase start
    phase_dv: np.ndarray  # (q,) speed change over the phase (smoothstep)
    phase_T: np.ndarray  # (q,) phase durations
    length_m: float
    duration: float

    def progress(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc length, speed and tangential acceleration at times ``t``."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.phase_t0, t, side="right") - 1, 0, len(self.phase_t0) - 1)
        T = self.phase_T[k]
        tau = np.minimum(t - self.phase_t0[k], T)
        integral, value, slope, _ = _smoothstep(tau / T)
        dv = self.phase_dv[k]
        return (np.minimum(self.phase_s0[k] + self.phase_v0[k] * tau + dv * T * integral, self.length_m),
                self.phase_v0[k] + dv * value, dv / T * slope)

    def geometry(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """North-east position, heading, curvature and curvature rate at arc lengths ``s``."""
        k = np.clip(np.searchsorted(self.seg_s0, s, side="right") - 1, 0, len(self.seg_s0) - 1)
        sigma = s - self.seg_s0[k]
        piece = (self.seg_theta0[k], self.seg_kappa0[k], self.seg_dkappa[k], self.seg_length[k])
        return (self.seg_p0[k] + _piece_offset(*piece, sigma), *_piece_heading(*piece, sigma))

    def altitude(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Down and its first and second derivatives along ``s``."""
        if len(self.knot_s) < 2 or np.all(self.knot_down == self.knot_down[0]):
            z = np.zeros_like(s)
            return np.full_like(s, self.knot_down[0]), z, z
        k = np.clip(np.searchsorted(self.knot_s, s, side="right") - 1, 0, len(self.knot_s) - 2)
        span = self.knot_s[k + 1] - self.knot_s[k]
        x = np.clip((s - self.knot_s[k]) / span, 0.0, 1.0)
        _, value, slope, curve = _smoothstep(x)
        dd = self.knot_down[k + 1] - self.knot_down[k]
        return self.knot_down[k] + dd * value, dd * slope / span, dd * curve / span**2

    def evaluate(self, t: np.ndarray) -> ReferenceSamples:
        t = np.asarray(t, dtype=float)
        s, sd, sdd = self.progress(t)
        ne, theta, kappa, dkappa = self.geometry(s)
        down, down_s, down_ss = self.altitude(s)
        tangent = np.column_stack([np.cos(theta), np.sin(theta)])
        normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
        vel = np.column_stack([tangent * sd[:, None], down_s * sd])
        acc = np.column_stack([tangent * sdd[:, None] + normal * (kappa * sd * sd)[:, None],
                               down_ss * sd * sd + down_s * sdd])
        return ReferenceSamples(t=t, pos=np.column_stack([ne, down]), vel=vel, acc=acc, yaw=theta,
                                yaw_rate=kappa * sd, yaw_acc=dkappa * sd * sd + kappa * sdd)

    def piece_times(self) -> np.ndarray:
        """Times at which the path starts each geometric piece, and its end (speed profile inverted)."""
        t = np.linspace(0.0, self.duration, max(2, int(self.duration * 50.0)))
        return np.interp(np.append(self.seg_s0, self.length_m), self.progress(t)[0], t)


def _ramp_time(dv: float, accel: float, jerk: float) -> float:
    """Duration of a smoothstep speed change ``dv``: peak acceleration ``1.875 |dv| / T`` at most
    ``accel`` and peak jerk ``5.77 |dv| / T^2`` at most ``jerk`` (the latter binds for small ``dv``)."""
    dv = abs(dv)
    return max(SMOOTHSTEP_PEAK * dv / accel, math.sqrt(SMOOTHSTEP_JERK_PEAK * dv / jerk))


def _ramp_length(v0: float, v1: float, accel: float, jerk: float) -> float:
    """Distance flown while the speed changes from ``v0`` to ``v1`` (see ``_ramp_time``)."""
    return 0.5 * (v0 + v1) * _ramp_time(v1 - v0, accel, jerk)


def _largest(fits: Callable[[float], bool], lo: float, hi: float) -> float:
    """The largest ``v`` in [lo, hi] with ``fits(v)``, given ``fits(lo)`` and ``fits`` monotone (bisection,
    returning a value that fits)."""
    if fits(hi):
        return hi
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def _reach(v0: float, length: float, cruise: float, accel: float, jerk: float) -> float:
    """The fastest speed, at most ``cruise``, that a ramp from ``v0`` reaches within ``length``."""
    return _largest(lambda v: _ramp_length(v0, v, accel, jerk) <= length, v0, cruise)


def _ramps_length(v_in: float, plateau: float, v_out: float, accel: float, jerk: float) -> float:
    return _ramp_length(v_in, plateau, accel, jerk) + _ramp_length(plateau, v_out, accel, jerk)


def _plateau(v_in: float, v_out: float, length: float, cruise: float, accel: float, jerk: float) -> float:
    """The fastest speed, at most ``cruise``, of a straight of ``length`` entered at ``v_in`` and left at
    ``v_out`` (with ``_ramp_length(v_in, v_out) <= length``, which the passes of ``_speed_phases`` ensure)."""
    return _largest(lambda v: _ramps_length(v_in, v, v_out, accel, jerk) <= length, max(v_in, v_out), cruise)


def _speed_phases(zones: list[tuple[float, float | None]], cruise: float, accel: float, jerk: float) -> np.ndarray:
    """Phases (t0, s0, v0, dv, T) flying ``zones`` of (length, fixed speed or None for a straight)."""
    speeds = [v for _, v in zones]
    fixed = [i for i, v in enumerate(speeds) if v is not None]
    for order in (range(len(zones)), reversed(range(len(zones)))):  # forward then backward pass
        prev = 0.0
        for i in order:
            length, v = zones[i][0], speeds[i]
            if v is None:
                prev = _reach(prev, length, cruise, accel, jerk)
            else:
                prev = speeds[i] = min(v, prev)
    phases, t, s = [], 0.0, 0.0

    def add(v0: float, v1: float, duration: float) -> None:
        nonlocal t, s
        if duration > 1e-9:
            phases.append((t, s, v0, v1 - v0, duration))
            t += duration
            s += 0.5 * (v0 + v1) * duration

    def known(i: int) -> float:  # a free zone lies between fixed ones (or the ends)
        v = speeds[i]
        if v is None:
            raise ValueError(f"speed zone {i} has no speed")
        return v

    for i, (length, _) in enumerate(zones):
        if i in fixed:
            add(known(i), known(i), length / known(i))
            continue
        v_in = known(i - 1) if i > 0 else 0.0
        v_out = known(i + 1) if i + 1 < len(zones) else 0.0
        plateau = _plateau(v_in, v_out, length, cruise, accel, jerk)
        add(v_in, plateau, _ramp_time(plateau - v_in, accel, jerk))
        add(plateau, plateau, max(length - _ramps_length(v_in, plateau, v_out, accel, jerk), 0.0) / plateau)
        add(plateau, v_out, _ramp_time(plateau - v_out, accel, jerk))
    return np.array(phases)


def plan_path(waypoints, cruise_mps: float, limits: KinematicLimits, slots: np.ndarray = NO_SLOTS,
              where: str = "path") -> PlannedPath:
    """A ``PlannedPath`` through NED ``waypoints`` (see the module docstring).

    ``slots``: (k, 2) (forward, right) offsets that move rigidly with the vehicle (its formation),
    (0, 0) included; fillet speeds respect ``limits`` (times ``PLANNING_MARGIN``) for all of them.
    Raises ``ConfigError`` naming ``where`` and the waypoint for a degenerate polyline.
    """
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[0] < 2:
        raise ConfigError(f"{where}: expected at least 2 waypoints, got {len(wp)}")
    lim = limits.scaled(PLANNING_MARGIN)
    cruise = min(cruise_mps, lim.speed_mps)
    legs = np.diff(wp[:, :2], axis=0)
    lengths = np.hypot(legs[:, 0], legs[:, 1])
    for i, length in enumerate(lengths):
        if length < MIN_SEGMENT_M:
            raise ConfigError(f"{where}: waypoints {i} and {i + 1} are {length:.3f} m apart horizontally "
                              f"(at least {MIN_SEGMENT_M} m)")
    headings = np.arctan2(legs[:, 1], legs[:, 0])
    deltas = (np.diff(headings) + math.pi) % (2.0 * math.pi) - math.pi
    corner_of: dict[int, tuple[float, float, float]] = {}  # vertex -> (delta, radius, tangent length)
    for k, delta in enumerate(deltas, start=1):
        if abs(delta) < COLLINEAR_RAD:
            continue
        if abs(delta) > MAX_CORNER_RAD:
            raise ConfigError(f"{where}: waypoint {k}: the path turns by {math.degrees(abs(delta)):.0f} deg "
                              f"(at most {math.degrees(MAX_CORNER_RAD):.0f})")
        unit = fillet_tangent_length(delta)
        room = 0.5 * min(lengths[k - 1], lengths[k])  # each leg is shared by the corners at its ends
        radius = min(room / unit, preferred_radius(delta, cruise, lim))
        corner_of[k] = (float(delta), radius, radius * unit)
    seg: list[tuple[float, np.ndarray, float, float, float]] = []  # (length, p0, theta0, kappa0, dkappa)
    zones: list[tuple[float, float | None]] = []
    knot_s = np.zeros(len(wp))
    s, theta = 0.0, float(headings[0])
    p = wp[0, :2].copy()

    def straight_to(point: np.ndarray) -> None:
        nonlocal s, p, theta
        step = point - p
        length = float(np.hypot(*step))
        if length > 1e-9:
            theta += (math.atan2(step[1], step[0]) - theta + math.pi) % (2.0 * math.pi) - math.pi
            seg.append((length, p.copy(), theta, 0.0, 0.0))
            if zones and zones[-1][1] is None:
                zones[-1] = (zones[-1][0] + length, None)
            else:
                zones.append((length, None))
            s += length
        p = point.copy()

    for k in range(1, len(wp) - 1):
        vertex = wp[k, :2]
        if k not in corner_of:
            straight_to(vertex)
            knot_s[k] = s
            continue
        delta, radius, tangent = corner_of[k]
        straight_to(vertex - tangent * np.array([math.cos(headings[k - 1]), math.sin(headings[k - 1])]))
        pieces = _fillet_pieces(delta, radius)
        theta_in = theta
        for i, (length, k0, dk) in enumerate(pieces):
            seg.append((length, p.copy(), theta, k0, dk))
            if i == 1:
                knot_s[k] = s + 0.5 * length
            p = p + _piece_offset(theta, k0, dk, length, length)
            theta = float(_piece_heading(theta, k0, dk, length, length)[0])
            s += length
        zones.append((3 * pieces[0][0], min(cruise, fillet_speed(delta, radius, slots, lim))))
        theta = theta_in + delta  # exact, free of quadrature error
        p = vertex + tangent * np.array([math.cos(theta), math.sin(theta)])
    straight_to(wp[-1, :2])
    knot_s[-1] = s
    phases = _speed_phases(zones, cruise, lim.accel_mps2, lim.accel_mps2 / JERK_TIME_S)
    piece_lengths, p0, theta0, kappa0, dkappa = (np.array(column) for column in zip(*seg, strict=True))
    return PlannedPath(
        waypoints=wp, seg_s0=np.concatenate([[0.0], np.cumsum(piece_lengths[:-1])]), seg_p0=p0, seg_theta0=theta0,
        seg_kappa0=kappa0, seg_dkappa=dkappa, seg_length=piece_lengths, knot_s=knot_s, knot_down=wp[:, 2].copy(),
        phase_t0=phases[:, 0], phase_s0=phases[:, 1], phase_v0=phases[:, 2],
        phase_dv=phases[:, 3], phase_T=phases[:, 4], length_m=s, duration=float(phases[-1, 0] + phases[-1, 4]),
    )


def slot_reference(leader: ReferenceSamples, offset: tuple[float, float, float]) -> ReferenceSamples:
    """The reference of a slot at (forward, right, down) ``offset`` rigidly attached to ``leader``.

    ``p = p_L + R(psi) d``, ``p' = v_L + psi' J R d``, ``p'' = a_L + psi'' J R d - psi'^2 R d``
    (``autopilot.control.formation.rigid_slot``).
    """
    pos, vel, acc = rigid_slot(leader.pos, leader.vel, leader.acc, leader.yaw, leader.yaw_rate, leader.yaw_acc, offset)
    return ReferenceSamples(t=leader.t, pos=pos, vel=vel, acc=acc,
                            yaw=leader.yaw, yaw_rate=leader.yaw_rate, yaw_acc=leader.yaw_acc)
