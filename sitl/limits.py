"""The limits PX4 applies to offboard setpoints, applied at the intake (docs/safety.md).

PX4's ``mavlink_receiver`` only checks setpoints for finiteness; its controllers saturate what
they are given.  The SITL applies the same saturations to the decoded setpoint, before the model
sees it, and counts every clamp and rejection (``LimitStats``):

- thrust of SET_ATTITUDE_TARGET outside [0, 1] (MAVLink: "normalized to 0 .. 1") is **rejected**
  (PX4 would saturate it; this is the one deliberate deviation);
- body rates and rate feed-forward are clamped to MC_ROLLRATE_MAX / MC_PITCHRATE_MAX /
  MC_YAWRATE_MAX (PX4's rate controller);
- velocity targets to MPC_XY_VEL_MAX (horizontal norm) and MPC_Z_VEL_MAX_UP / MPC_Z_VEL_MAX_DN
  (PX4's position controller);
- acceleration targets to what the tilt limit (MPC_TILTMAX_AIR) and the thrust range allow:
  horizontal norm g tan(tilt), vertical g (1 / MPC_THR_HOVER - 1) up and g down;
- position targets outside the geofence (GF_MAX_HOR_DIST / GF_MAX_VER_DIST from home, when > 0)
  or farther than ``SANITY_DISTANCE_M`` from home are rejected.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace

from autopilot.control.rotation import Vector3

from .parameters import ParamTable
from .setpoints import AttitudeSetpoint, BodyRateSetpoint, PositionSetpoint, Setpoint

GRAVITY = 9.81
SANITY_DISTANCE_M = 10_000.0  # a position target farther than this from home is never flown
RATE_PARAMS = ("MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX")


@dataclass
class LimitStats:
    """What the limits did to the setpoints received: rejections and clamps, by reason."""

    rejected: Counter[str] = field(default_factory=Counter)  # thrust_range, position_fence, position_sanity
    clamped: Counter[str] = field(default_factory=Counter)  # rate, velocity, acceleration


def _clamp(value: float, low: float, high: float) -> float:
    return value if math.isnan(value) else min(max(value, low), high)


def _clamp_norm_xy(v: Vector3, limit: float) -> Vector3:
    """``v`` with its horizontal norm at most ``limit`` (NaN components stay NaN, count as 0)."""
    x, y = (0.0 if math.isnan(c) else c for c in v[:2])
    norm = math.hypot(x, y)
    if norm <= limit:
        return v
    scale = limit / norm
    return (v[0] * scale, v[1] * scale, v[2])


class SetpointLimits:
    """Saturates or rejects decoded setpoints with one vehicle's parameters (read at every call)."""

    def __init__(self, params: ParamTable) -> None:
        self._params = params
        self.stats = LimitStats()

    def _p(self, name: str) -> float:
        return self._params[name]

    def apply(self, sp: Setpoint, home: Vector3, position: Vector3) -> Setpoint | None:
        """``sp`` within the limits, or None (rejected, counted)."""
        if isinstance(sp, (AttitudeSetpoint, BodyRateSetpoint)):
            if not 0.0 <= sp.thrust <= 1.0:
                self.stats.rejected["thrust_range"] += 1
                return None
            if isinstance(sp, AttitudeSetpoint):
                return replace(sp, rate_ff=self._rates(sp.rate_ff))
            return replace(sp, rates=self._rates(sp.rates))
        if isinstance(sp, PositionSetpoint):
            return self._position(sp, home, position)
        return sp

    def _rates(self, rates: Vector3) -> Vector3:
        limits = [math.radians(self._p(name)) for name in RATE_PARAMS]
        r = (_clamp(rates[0], -limits[0], limits[0]), _clamp(rates[1], -limits[1], limits[1]),
             _clamp(rates[2], -limits[2], limits[2]))
        if r != rates:
            self.stats.clamped["rate"] += 1
        return r

    def _position(self, sp: PositionSetpoint, home: Vector3, position: Vector3) -> PositionSetpoint | None:
        reason = self.fence_violation(sp.position, home, position)
        if reason is not None:
            self.stats.rejected[reason] += 1
            return None
        vel = _clamp_norm_xy(sp.velocity, self._p("MPC_XY_VEL_MAX"))
        vel = (vel[0], vel[1], _clamp(vel[2], -self._p("MPC_Z_VEL_MAX_UP"), self._p("MPC_Z_VEL_MAX_DN")))
        tilt = math.radians(self._p("MPC_TILTMAX_AIR"))
        acc = _clamp_norm_xy(sp.acceleration, GRAVITY * math.tan(tilt))
        up = GRAVITY * (1.0 / self._p("MPC_THR_HOVER") - 1.0)
        acc = (acc[0], acc[1], _clamp(acc[2], -up, GRAVITY))
        yaw_limit = math.radians(self._p("MC_YAWRATE_MAX"))
        yaw_rate = _clamp(sp.yaw_rate, -yaw_limit, yaw_limit)
        if _differs(vel, sp.velocity):
            self.stats.clamped["velocity"] += 1
        if _differs(acc, sp.acceleration):
            self.stats.clamped["acceleration"] += 1
        if yaw_rate != sp.yaw_rate:
            self.stats.clamped["rate"] += 1
        return replace(sp, velocity=vel, acceleration=acc, yaw_rate=yaw_rate)

    def fence_violation(self, target: Vector3, home: Vector3, position: Vector3) -> str | None:
        """Why a position target is outside the fence (None: inside); unset axes count as where the vehicle is."""
        x, y, z = (p if math.isnan(t) else t for t, p in zip(target, position, strict=True))
        horizontal = math.hypot(x - home[0], y - home[1])
        up = home[2] - z
        if horizontal > SANITY_DISTANCE_M or abs(up) > SANITY_DISTANCE_M:
            return "position_sanity"
        max_h, max_v = self._p("GF_MAX_HOR_DIST"), self._p("GF_MAX_VER_DIST")
        if (max_h > 0.0 and horizontal > max_h) or (max_v > 0.0 and up > max_v):
            return "position_fence"
        return None


def _differs(a: Vector3, b: Vector3) -> bool:
    return any(not (x == y or (math.isnan(x) and math.isnan(y))) for x, y in zip(a, b, strict=True))
