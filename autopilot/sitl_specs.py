"""A mission as the bundled SITL's vehicles and configuration.

``sitl`` knows nothing of missions (it imports only the control laws); this is where a
``Mission`` becomes ``sitl.config.VehicleSpec``s and a ``sitl.server.SitlConfig``.  Used by
``formation sitl MISSION`` (``autopilot.sitl_cli``) and the companion's bundled SITL.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from sitl.clock import WallClock
from sitl.config import FIRMWARES, VehicleSpec
from sitl.server import SitlConfig, SitlServer

from .mission import Mission, start_positions


def vehicle_specs(mission: Mission, firmware: str = "px4") -> list[VehicleSpec]:
    """The mission's vehicles in leader-first order, at their start positions, answering as ``firmware``.

    ``firmware`` "px4" or "ardupilot" (``sitl.ardupilot``: ArduCopter / ArduRover).
    Airframe, gains and limits are left to the ``SitlConfig`` (``sitl_config``), so a caller can
    override them for every vehicle at once.
    """
    starts = start_positions(mission)
    if firmware not in FIRMWARES:
        raise ValueError(f"firmware: expected one of {', '.join(FIRMWARES)}, got {firmware!r}")
    return [VehicleSpec(v.name, v.type, starts[v.name][0], starts[v.name][1], firmware=firmware)
            for v in mission.ordered_vehicles()]


def sitl_config(mission: Mission, **overrides: Any) -> SitlConfig:
    """Airframe, rover, limits, gains, plant, disturbance and seed of ``mission``, then ``overrides``."""
    base = SitlConfig(seed=mission.seed, airframe=mission.airframe, ugv=mission.ugv, limits=mission.limits,
                      gains=mission.gain_set(), plant=mission.plant, disturbance=mission.disturbance)
    return replace(base, **overrides)


def sitl_server(mission: Mission, config: SitlConfig | None = None, wall: WallClock | None = None) -> SitlServer:
    """A server of the mission's vehicles; ``config`` defaults to ``sitl_config(mission)``."""
    return SitlServer(vehicle_specs(mission), config or sitl_config(mission), wall)
