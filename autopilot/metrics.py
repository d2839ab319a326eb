"""Tracking metrics of a flown or simulated mission, shared by `simulate` and `fly`.

Producers (the in-process simulator, the companion's telemetry recorder) turn what they have into
``VehicleTrace`` objects on one common time grid; ``controller_metrics`` computes the numbers that
metrics.json carries (keys fixed by the issue: abs_error_at, rms_error_m,
max_xy_error_after_disturbance_m, settling_time_s, thrust/tilt command variation, formation
rms_offset_error_m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class VehicleTrace:
    name: str
    kind: str  # "quad" | "rover"
    t: np.ndarray  # (n,) s, common to all traces of a run
    pos: np.ndarray  # (n, 3) NED m
    ref_pos: np.ndarray  # (n, 3) NED m
    yaw: np.ndarray  # (n,) rad
    thrust_variation_n: float = 0.0  # sum of |delta U1| over the commands sent, N
    tilt_variation_rad: float = 0.0  # sum of |delta roll_cmd| + |delta pitch_cmd|, rad
    follows: str | None = None
    offset_m: tuple[float, float, float] | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)  # optional series for plots
    valid_until_s: float | None = None  # its figures only up to this time (a lost or released vehicle)

    @property
    def valid(self) -> np.ndarray:
        """(n,) bool: samples inside the valid window, with finite positions and references."""
        ok = np.all(np.isfinite(self.pos), axis=1) & np.all(np.isfinite(self.ref_pos), axis=1)
        return ok if self.valid_until_s is None else ok & (self.t <= self.valid_until_s + 1e-9)

    @property
    def error(self) -> np.ndarray:
        return self.pos - self.ref_pos

    @property
    def error_xy(self) -> np.ndarray:
        e = self.error
        return np.hypot(e[:, 0], e[:, 1])


def _finite(x: float) -> float | None:
    """JSON-safe number: None for NaN/inf (never written as NaN)."""
    return float(x) if math.isfinite(x) else None


def settling_time(t: np.ndarray, error_xy: np.ndarray, onset_s: float, band_m: float) -> float | None:
    """Seconds from ``onset_s`` until ``error_xy`` stays below ``band_m``; None if it never does."""
    after = t >= onset_s
    if not np.any(after):
        return None
    outside = np.nonzero(after & (error_xy >= band_m))[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == t.size - 1:
        return None
    return float(t[last + 1] - onset_s)


def offset_errors(leader: VehicleTrace, follower: VehicleTrace) -> np.ndarray:
    """|actual - desired| horizontal offset in the leader frame, per sample (10)-(11)."""
    c, s = np.cos(leader.yaw), np.sin(leader.yaw)
    d = follower.pos[:, :2] - leader.pos[:, :2]
    forward = c * d[:, 0] + s * d[:, 1]
    right = -s * d[:, 0] + c * d[:, 1]
    if follower.offset_m is None:
        raise ValueError(f"{follower.name} has no formation offset")
    fwd_d, right_d, _ = follower.offset_m
    return np.hypot(forward - fwd_d, right - right_d)


def _valid_offset_errors(leader: VehicleTrace, follower: VehicleTrace) -> np.ndarray:
    """``offset_errors`` over the samples valid for both."""
    both = leader.valid & follower.valid
    errors = offset_errors(leader, follower)
    return errors[both & np.isfinite(errors)]


def vehicle_metrics(tr: VehicleTrace, report_at: tuple[float, ...], onset_s: float, band_m: float,
                    duration_s: float) -> dict:
    """Its figures over its valid window only (``VehicleTrace.valid``); None where there is no valid sample."""
    valid = tr.valid
    t, e, exy = tr.t[valid], tr.error[valid], tr.error_xy[valid]
    abs_at: dict[str, dict[str, float | None]] = {}
    for at in report_at:
        inside = t.size > 0 and at <= t[-1] + 0.01  # a report time after the valid window: no figure
        i = int(np.argmin(np.abs(t - at))) if inside else 0
        abs_at[f"{at:.1f}"] = ({axis: _finite(abs(e[i, k])) for k, axis in enumerate("xyz")} if inside
                               else dict.fromkeys("xyz"))
    rms = np.sqrt(np.mean(e * e, axis=0)) if t.size else np.full(3, np.nan)
    after = t >= onset_s
    max_after = float(np.max(exy[after])) if np.any(after) else float("nan")
    return {
        "abs_error_at": abs_at,
        "rms_error_m": {axis: _finite(rms[k]) for k, axis in enumerate("xyz")},
        "max_xy_error_after_disturbance_m": _finite(max_after),
        "settling_time_s": settling_time(t, exy, onset_s, band_m) if t.size else None,
        "thrust_total_variation_per_s": _finite(tr.thrust_variation_n / duration_s),
        "tilt_cmd_total_variation_per_s": _finite(tr.tilt_variation_rad / duration_s),
        "final_xy_error_m": _finite(float(exy[-1])) if t.size else None,
        "valid_until_s": _finite(float(t[-1])) if tr.valid_until_s is not None and t.size else (
            None if tr.valid_until_s is None else 0.0),
    }


def estimate_metrics(tr: VehicleTrace, onset_s: float) -> dict:
    """A vehicle with an estimator (``extra["est_pos"]``): the estimated error (estimate vs reference, what
    the companion believes) and the estimator's own error (estimate vs truth), over its valid window."""
    est = tr.extra["est_pos"]
    ok = tr.valid & np.all(np.isfinite(est), axis=1)
    t, e_est, e_own = tr.t[ok], (est - tr.ref_pos)[ok], (est - tr.pos)[ok]
    after = t >= onset_s

    def block(e: np.ndarray) -> dict:
        exy = np.hypot(e[:, 0], e[:, 1])
        rms = np.sqrt(np.mean(e * e, axis=0)) if t.size else np.full(3, np.nan)
        return {
            "rms_error_m": {axis: _finite(rms[k]) for k, axis in enumerate("xyz")},
            "max_xy_error_after_disturbance_m": _finite(float(np.max(exy[after])) if np.any(after) else math.nan),
            "max_xy_error_m": _finite(float(np.max(exy)) if t.size else math.nan),
            "final_xy_error_m": _finite(float(exy[-1])) if t.size else None,
        }

    own = block(e_own)
    if "est_sigma" in tr.extra and t.size:
        sigma = tr.extra["est_sigma"][ok]
        own["mean_sigma_m"] = {axis: _finite(float(np.mean(sigma[:, k]))) for k, axis in enumerate("xyz")}
    return {"estimated": block(e_est), "estimator": own}


def controller_metrics(traces: list[VehicleTrace], report_at: tuple[float, ...], onset_s: float,
                       band_m: float, duration_s: float) -> dict:
    """Per vehicle the **true** error's figures (truth vs reference); a vehicle with an estimator adds
    ``estimated`` (estimate vs reference) and ``estimator`` (estimate vs truth) blocks."""
    by_name = {tr.name: tr for tr in traces}
    vehicles = {tr.name: vehicle_metrics(tr, report_at, onset_s, band_m, duration_s) for tr in traces}
    for tr in traces:
        if "est_pos" in tr.extra:
            vehicles[tr.name].update(estimate_metrics(tr, onset_s))
    offset_sq = {tr.name: _valid_offset_errors(by_name[tr.follows], tr) ** 2 for tr in traces if tr.follows}
    pooled = np.concatenate(list(offset_sq.values())) if offset_sq else np.zeros(0)
    rms_offset = float(np.sqrt(np.mean(pooled))) if pooled.size else (0.0 if not offset_sq else float("nan"))
    per_follower = {name: _finite(float(np.sqrt(np.mean(sq)))) if sq.size else None for name, sq in offset_sq.items()}
    formation = {"rms_offset_error_m": _finite(rms_offset), "per_follower_rms_m": per_follower}
    return {"vehicles": vehicles, "formation": formation}
