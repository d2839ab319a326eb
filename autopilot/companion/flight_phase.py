"""The companion's flight phases and the loop segments its ticker steps through them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np

from autopilot.formation_loop import FormationLoop


class FlightPhase(Enum):
    CONNECT = "connect"
    HEALTHY = "healthy"
    STREAM = "stream"
    ARM = "arm"
    OFFBOARD = "offboard"
    APPROACH = "approach"
    MISSION = "mission"
    STOP = "stop"
    LAND = "land"
    DONE = "done"
    ABORT = "abort"


AIRBORNE_PHASES = frozenset({FlightPhase.APPROACH, FlightPhase.MISSION, FlightPhase.STOP})
FINAL_PHASES = frozenset({FlightPhase.LAND, FlightPhase.ABORT, FlightPhase.DONE})  # segments no longer set them


@dataclass
class Segment:
    """A loop the ticker steps for ``n_ticks`` ticks (None: holds tick 0), then ``then()`` (if any)."""

    phase: FlightPhase
    loop: FormationLoop
    n_ticks: int | None = None
    then: Callable[[], Segment] | None = None
    on_start: Callable[[float, np.ndarray], None] | None = None  # (nominal time, measured states) of tick 0
    record: bool = False
    k0: int = 0  # global tick of its tick 0, set when it starts

    def local_tick(self, k: int) -> int | None:
        """Its tick at global tick ``k``; None once it has run all its ticks."""
        if self.n_ticks is None:
            return 0
        local = k - self.k0
        return local if local < self.n_ticks else None

    def is_last(self, local: int) -> bool:
        """``local`` is the last tick of the last segment of the course."""
        return self.then is None and self.n_ticks is not None and local == self.n_ticks - 1
