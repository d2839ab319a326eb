"""Reference trajectories with analytic first and second derivatives, in the NED world frame.

Every trajectory evaluates vectorised over an array of times and returns ``ReferenceSamples``;
``ReferenceSamples.table()`` packs them in the ``formation.REF_*`` layout that the control loops
read (position, velocity, acceleration, yaw, yaw rate, yaw acceleration).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from .formation import REF_ACC, REF_N, REF_POS, REF_VEL, REF_YAW, REF_YAW_ACC, REF_YAW_RATE


@dataclass(frozen=True)
class ReferenceSamples:
    t: np.ndarray  # (N,)
    pos: np.ndarray  # (N, 3) NED, m
    vel: np.ndarray  # (N, 3) m/s
    acc: np.ndarray  # (N, 3) m/s^2
    yaw: np.ndarray  # (N,) rad
    yaw_rate: np.ndarray  # (N,) rad/s
    yaw_acc: np.ndarray  # (N,) rad/s^2

    def table(self) -> np.ndarray:
        out = np.zeros((self.t.shape[0], REF_N))
        out[:, REF_POS:REF_POS + 3] = self.pos
        out[:, REF_VEL:REF_VEL + 3] = self.vel
        out[:, REF_ACC:REF_ACC + 3] = self.acc
        out[:, REF_YAW] = self.yaw
        out[:, REF_YAW_RATE] = self.yaw_rate
        out[:, REF_YAW_ACC] = self.yaw_acc
        return out


class Trajectory(ABC):
    """A reference defined for t >= 0 (held at its end value after ``duration``)."""

    duration: float

    @abstractmethod
    def evaluate(self, t: np.ndarray) -> ReferenceSamples: ...

    def at(self, t: float) -> ReferenceSamples:
        return self.evaluate(np.array([float(t)]))


@dataclass(frozen=True)
class Spiral(Trajectory):
    """The paper's reference: X = r t sin(w t), Y = r t cos(w t), altitude = c t (climbing).

    The paper's X is mapped to north and Y to east; its altitude Z = t means climbing, so NED down
    is ``start_down - climb_rate t``.  ``yaw_rate`` (0 in the paper) turns the heading at a constant
    rate, which exercises the formation's rotation (18).
    """

    radius_rate: float = 0.1  # m/s
    angular_rate: float = 1.0  # rad/s
    climb_rate: float = 1.0  # m/s
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw0: float = 0.0
    yaw_rate: float = 0.0
    duration: float = math.inf

    def evaluate(self, t: np.ndarray) -> ReferenceSamples:
        t = np.asarray(t, dtype=float)
        r, w = self.radius_rate, self.angular_rate
        s, c = np.sin(w * t), np.cos(w * t)
        pos = np.stack([r * t * s, r * t * c, -self.climb_rate * t], axis=-1) + np.asarray(self.start)
        vel = np.stack([r * s + r * t * w * c, r * c - r * t * w * s, np.full_like(t, -self.climb_rate)], axis=-1)
        acc = np.stack(
            [2 * r * w * c - r * t * w * w * s, -2 * r * w * s - r * t * w * w * c, np.zeros_like(t)], axis=-1
        )
        return ReferenceSamples(
            t=t, pos=pos, vel=vel, acc=acc, yaw=self.yaw0 + self.yaw_rate * t,
            yaw_rate=np.full_like(t, self.yaw_rate), yaw_acc=np.zeros_like(t),
        )


def quintic_coefficients(p0, v0, a0, p1, v1, a1, T):
    """Coefficients c0..c5 (per axis, shape (6, dims)) of the quintic Hermite over [0, T]."""
    T2, T3, T4, T5 = T * T, T**3, T**4, T**5
    c0, c1, c2 = p0, v0, 0.5 * a0
    dp = p1 - (c0 + c1 * T + c2 * T2)
    dv = v1 - (c1 + 2 * c2 * T)
    da = a1 - 2 * c2
    c3 = (10 * dp - 4 * dv * T + 0.5 * da * T2) / T3
    c4 = (-15 * dp + 7 * dv * T - da * T2) / T4
    c5 = (6 * dp - 3 * dv * T + 0.5 * da * T2) / T5
    return np.stack([c0, c1, c2, c3, c4, c5])


@dataclass(frozen=True, init=False)
class WaypointPath(Trajectory):
    """A C2 path through waypoints: quintic Hermite segments (minimum-jerk shape between knots).

    Knot velocities are Catmull-Rom (central differences), zero at the ends; knot accelerations
    are zero, so velocity and acceleration are continuous everywhere.  Yaw is held per waypoint
    segment start-to-end with the same quintic blend.
    """

    points: np.ndarray
    times: np.ndarray
    yaws: np.ndarray
    duration: float
    _coeffs: np.ndarray = field(repr=False, compare=False)  # (segments, 6, 4) quintic coefficients

    def __init__(self, points, times=None, *, speed: float | None = None, yaws=None):
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ValueError("waypoints must be an (N>=2, 3) array of NED positions")
        if times is None:
            if speed is None or speed <= 0:
                raise ValueError("give waypoint times or a positive speed")
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            # A quintic with zero end velocity peaks at 1.875x its mean speed.
            times = np.concatenate([[0.0], np.cumsum(np.maximum(seg * 1.875 / speed, 1e-3))])
        tk = np.asarray(times, dtype=float)
        if tk.shape != (pts.shape[0],) or np.any(np.diff(tk) <= 0):
            raise ValueError("waypoint times must be strictly increasing, one per waypoint")
        yk = np.zeros(pts.shape[0]) if yaws is None else np.unwrap(np.asarray(yaws, dtype=float))
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "times", tk - tk[0])
        object.__setattr__(self, "yaws", yk)
        object.__setattr__(self, "duration", float(tk[-1] - tk[0]))
        knots = np.column_stack([pts, yk])
        vel = np.zeros_like(knots)
        if pts.shape[0] > 2:
            vel[1:-1] = (knots[2:] - knots[:-2]) / (self.times[2:] - self.times[:-2])[:, None]
        zero = np.zeros(knots.shape[1])
        coeffs = [
            quintic_coefficients(knots[k], vel[k], zero, knots[k + 1], vel[k + 1], zero,
                                 self.times[k + 1] - self.times[k])
            for k in range(pts.shape[0] - 1)
        ]
        object.__setattr__(self, "_coeffs", np.stack(coeffs))  # (segments, 6, 4)

    def evaluate(self, t: np.ndarray) -> ReferenceSamples:
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        seg = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        tau = (t - self.times[seg])[:, None]
        c = self._coeffs[seg]  # (N, 6, 4)
        p = sum(c[:, k] * tau**k for k in range(6))
        v = sum(k * c[:, k] * tau ** (k - 1) for k in range(1, 6))
        a = sum(k * (k - 1) * c[:, k] * tau ** (k - 2) for k in range(2, 6))
        return ReferenceSamples(t=t, pos=p[:, :3], vel=v[:, :3], acc=a[:, :3], yaw=p[:, 3], yaw_rate=v[:, 3],
                                yaw_acc=a[:, 3])


@dataclass(frozen=True)
class Hover(Trajectory):
    """Hold a fixed point and heading."""

    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    duration: float = math.inf

    def evaluate(self, t: np.ndarray) -> ReferenceSamples:
        t = np.asarray(t, dtype=float)
        n = t.shape[0]
        z = np.zeros((n, 3))
        return ReferenceSamples(
            t=t, pos=np.tile(np.asarray(self.point, dtype=float), (n, 1)), vel=z, acc=z.copy(),
            yaw=np.full(n, self.yaw), yaw_rate=np.zeros(n), yaw_acc=np.zeros(n),
        )
