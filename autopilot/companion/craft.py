"""One mission vehicle under the companion: where to find it (``Target``), its state (``Craft``)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from link import Connection, SetpointStream, Vehicle

from .clock_sync import ClockOffset
from .flight_modes import FlightModes
from .measurement import MeasuredState
from .setpoint_paths import SetpointPath


class Status(Enum):
    WAITING = "waiting"
    READY = "ready"
    CONTROLLED = "controlled"  # the companion computes and sends its setpoints
    HOLDING = "holding"  # hold commanded, still flown until the vehicle answers
    HELD = "held"
    LOST = "lost"
    LANDING = "landing"
    DONE = "done"


@dataclass(frozen=True)
class Target:
    """Where to find one mission vehicle: its connection and, when it shares one, its system id."""

    name: str
    connection: Connection
    system_id: int | None = None


@dataclass
class Craft:
    """One mission vehicle under the companion."""

    index: int
    name: str
    is_quad: bool
    target: Target
    state: MeasuredState
    vehicle: Vehicle | None = None
    clock_offset: ClockOffset | None = None
    path: SetpointPath | None = None  # its modes and setpoint stream, once configured
    status: Status = Status.WAITING
    measurement_age_s: float = 0.0  # of the position sample the loop used
    silence_s: float = 0.0  # since the last position sample arrived

    @property
    def link(self) -> Vehicle:
        assert self.vehicle is not None, f"{self.name} is not connected"
        return self.vehicle

    @property
    def setpoints(self) -> SetpointPath:
        assert self.path is not None, f"{self.name} is not configured"
        return self.path

    @property
    def modes(self) -> FlightModes | None:
        return self.path.modes if self.path is not None else None

    @property
    def stream(self) -> SetpointStream | None:
        """Its setpoint stream while it is flown (None before and after)."""
        return self.path.stream if self.path is not None else None

    def stop_setpoints(self) -> None:
        if self.path is not None:
            self.path.close()
