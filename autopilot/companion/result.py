"""What a flight produced: ``FlightResult`` (traces from mission t = 0, loop timing, link figures)."""

from __future__ import annotations

from collections.abc import Collection, Iterable
from dataclasses import dataclass, field

from autopilot.metrics import VehicleTrace
from autopilot.mission import Mission

from .craft import Craft
from .ticker import LoopTiming


@dataclass
class FlightResult:
    mission: Mission
    controller: str
    gains: str
    rate_hz: float
    delay_compensation: bool
    outcome: str  # "completed", or why the mission ended early
    altitude_shift_m: float
    traces: list[VehicleTrace]
    timing: LoopTiming
    mission_wall_s: float
    link: dict[str, dict]
    valid_until_s: dict[str, float | None] = field(default_factory=dict)  # per vehicle (None: all flown)
    events: list[str] = field(default_factory=list)  # what the policies did, in order

    @property
    def realtime_factor(self) -> float:
        """Mission seconds flown per wall second (0 before the mission)."""
        flown = float(self.traces[0].t[-1]) if self.traces else 0.0
        return flown / self.mission_wall_s if self.mission_wall_s > 0 else 0.0


def link_summary(crafts: Iterable[Craft], released: Collection[int] = ()) -> dict[str, dict]:
    """Per vehicle: its status, telemetry age and round trip (ms), loss ratio, link losses, messages, and the
    messages its handle rejected per reason (binding, HEARTBEAT identity or confirmation, telemetry gates)."""
    link: dict[str, dict] = {}
    for c in crafts:
        if c.vehicle is None:  # never connected
            link[c.name] = {"status": c.status.value, "telemetry_age_ms": None, "round_trip_ms": None,
                            "loss_ratio": 0.0, "link_losses": 0, "rx_messages": 0, "rejected": {}}
            continue
        v, stats = c.link, c.link.stats
        delay = c.clock_offset.delay_s if c.clock_offset is not None else None
        link[c.name] = {
            "status": "released" if c.index in released else c.status.value,
            "telemetry_age_ms": None if delay is None else delay * 1e3,
            "round_trip_ms": None if v.round_trip_s is None else v.round_trip_s * 1e3,
            "loss_ratio": stats.loss_ratio,
            "link_losses": stats.link_losses,
            "rx_messages": stats.rx_messages,
            "rejected": {reason: n for reason, n in stats.rejected.items() if n},  # link.gates, link.heartbeats
        }
    return link
