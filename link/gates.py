"""Sanity gates on telemetry: a sample that cannot be physical never becomes the latest one.

:class:`TelemetryGate` checks each decoded sample of one vehicle before
:class:`~link.vehicle_state.VehicleState` stores it, and before anything
listening to the vehicle's accepted messages (a clock estimator, a control
loop) sees it.  It answers with a rejection reason (``None``: accepted):

* ``non_finite``: a NaN or infinite field;
* ``envelope``: outside the physical envelope -- speed above ``max_speed_mps``,
  a position coordinate beyond ``max_range_m``, tilt (angle of the body z axis
  from the vertical) above ``max_tilt_deg``, an angle outside [-pi, pi], a body
  rate above ``max_rate_radps``;
* ``jump``: position moved more than ``|v| dt + a_max dt^2 / 2 + margin`` since
  the last accepted sample (``dt`` the larger of the two clocks' intervals), or
  velocity changed by more than ``a_max dt + margin``;
* ``clock``: ``time_boot_ms`` went backwards for its message type, or the
  sample's lead (``time_boot - arrival``) differs from the vehicle's clock lead
  by more than ``max_clock_skew_s`` -- a clock jump.  After ``rebase_after_s``
  of nothing but clock rejections the vehicle's clock is taken to have
  restarted (a reboot) and the next sample starts a new time base.

The defaults are generous for multirotors and rovers and far below anything a
poisoned float (3e38) or timestamp (0xFFFFFFF0) gives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .telemetry import Attitude, PositionNed, Sample, is_finite

__all__ = ["REJECTION_REASONS", "TelemetryGate", "TelemetryLimits"]

REJECTION_REASONS = ("non_finite", "envelope", "jump", "clock")


@dataclass(frozen=True, slots=True)
class TelemetryLimits:
    """The physical envelope of a vehicle's telemetry (see the module docstring)."""

    max_speed_mps: float = 30.0
    max_range_m: float = 100_000.0
    max_tilt_deg: float = 80.0
    max_rate_radps: float = 30.0
    max_accel_mps2: float = 30.0
    jump_margin_m: float = 0.5
    velocity_margin_mps: float = 2.0
    max_clock_skew_s: float = 1.0
    rebase_after_s: float = 1.0


_ANGLE_LIMIT = math.pi + 1e-6


class TelemetryGate:
    """Accepts or rejects one vehicle's samples against ``limits``; remembers what it accepted."""

    def __init__(self, limits: TelemetryLimits | None = None) -> None:
        self.limits = limits or TelemetryLimits()
        self._cos_max_tilt = math.cos(math.radians(self.limits.max_tilt_deg))
        self._position: PositionNed | None = None
        self._last_boot_ms: dict[str, int] = {}  # per message type
        self._lead_s: float | None = None  # max over accepted samples of time_boot - arrival
        self._clock_rejected_since: float | None = None
        self.clock_resets = 0

    def check(self, sample: Sample, kind: str | None = None) -> str | None:
        """The rejection reason of ``sample`` (``None``: accepted, and remembered as the latest).

        ``kind`` (default: the sample's class name) names the message type whose ``time_boot_ms``
        must not go backwards.
        """
        kind = kind or type(sample).__name__
        reason = self._reason(sample, kind)
        if reason is None:
            self._accept(sample, kind)
        return reason

    def _reason(self, sample: Sample, kind: str) -> str | None:
        if not is_finite(sample):
            return "non_finite"
        if isinstance(sample, PositionNed):
            reason = self._position_reason(sample)
        elif isinstance(sample, Attitude):
            reason = self._attitude_reason(sample)
        else:
            reason = None
        return reason or self._clock_reason(sample, kind)

    # ------------------------------------------------------------ envelopes

    def _position_reason(self, sample: PositionNed) -> str | None:
        limits = self.limits
        speed = math.hypot(*sample.velocity)
        if speed > limits.max_speed_mps or any(abs(c) > limits.max_range_m for c in sample.position):
            return "envelope"
        previous = self._position
        if previous is None:
            return None
        dt = self._interval_s(previous, sample)
        allowed = math.hypot(*previous.velocity) * dt + 0.5 * limits.max_accel_mps2 * dt * dt + limits.jump_margin_m
        moved = math.dist(sample.position, previous.position)
        changed = math.dist(sample.velocity, previous.velocity)
        if moved > allowed or changed > limits.max_accel_mps2 * dt + limits.velocity_margin_mps:
            return "jump"
        return None

    def _attitude_reason(self, sample: Attitude) -> str | None:
        limits = self.limits
        if any(abs(a) > _ANGLE_LIMIT for a in (sample.roll, sample.pitch, sample.yaw)):
            return "envelope"
        if math.cos(sample.roll) * math.cos(sample.pitch) < self._cos_max_tilt:
            return "envelope"
        if math.hypot(*sample.body_rates) > limits.max_rate_radps:
            return "envelope"
        return None

    @staticmethod
    def _interval_s(previous: Sample, sample: Sample) -> float:
        """Time between two samples: the larger of the arrival and (when both have one) the boot-clock interval."""
        dt = abs(sample.received_at - previous.received_at)
        if sample.time_boot_ms is not None and previous.time_boot_ms is not None:
            dt = max(dt, abs(sample.time_boot_ms - previous.time_boot_ms) * 1e-3)
        return dt

    # ------------------------------------------------------------ clock

    def _clock_reason(self, sample: Sample, kind: str) -> str | None:
        if sample.time_boot_ms is None:
            return None
        if self._clock_rejected_since is not None and (
            sample.received_at - self._clock_rejected_since > self.limits.rebase_after_s
        ):
            self._rebase()
        last = self._last_boot_ms.get(kind)
        lead = sample.time_boot_ms * 1e-3 - sample.received_at
        if (last is not None and sample.time_boot_ms < last) or (
            self._lead_s is not None and abs(lead - self._lead_s) > self.limits.max_clock_skew_s
        ):
            if self._clock_rejected_since is None:
                self._clock_rejected_since = sample.received_at
            return "clock"
        return None

    def _rebase(self) -> None:
        """The vehicle's clock restarted (or jumped for good): forget the old time base."""
        self._last_boot_ms.clear()
        self._lead_s = None
        self._position = None
        self._clock_rejected_since = None
        self.clock_resets += 1

    def _accept(self, sample: Sample, kind: str) -> None:
        if isinstance(sample, PositionNed):
            self._position = sample
        if sample.time_boot_ms is not None:
            self._clock_rejected_since = None
            self._last_boot_ms[kind] = sample.time_boot_ms
            lead = sample.time_boot_ms * 1e-3 - sample.received_at
            self._lead_s = lead if self._lead_s is None else max(self._lead_s, lead)
