"""How the companion flies (``FlyOptions``, from `formation fly`'s flags)."""

from __future__ import annotations

from dataclasses import dataclass

from link import CommandPolicy


@dataclass(frozen=True)
class FlyOptions:
    controller: str | None = None  # default: the mission's
    gains: str | None = None  # default: the mission's [fly].gains, else its [controller].gains
    rate_hz: float = 100.0
    delay_compensation: bool = True
    lost_after_s: float = 0.5  # telemetry silence after which a vehicle is lost
    connect_timeout_s: float = 30.0
    healthy_timeout_s: float = 30.0
    stream_lead_s: float = 1.5  # setpoints stream this long before OFFBOARD is requested (PX4: >= 1 s)
    land_timeout_s: float = 240.0
    disarm_after_s: float = 5.0  # landed this long and still armed: disarm explicitly
    command_policy: CommandPolicy = CommandPolicy()


DEFAULT_OPTIONS = FlyOptions()
