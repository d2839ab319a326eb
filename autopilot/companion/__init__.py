"""The asyncio companion: `formation fly` flies a mission's formation over MAVLink (docs/fly.md).

Modules: ``runner`` (``Companion``: runs the ticker and the script, aborts on failure),
``script`` (the flight phases, connect to land), ``ticker`` (the loop's deadlines, ``LoopTiming``),
``control_tick`` (one tick: measure, predict, step, send), ``policies`` (lost vehicles, abort),
``setpoint_paths`` (``SetpointPath``: one class per autopilot and vehicle kind), ``craft``
(``Target``, ``Craft``, ``Status``), ``flight_phase`` (``FlightPhase``, ``Segment``), ``options``
(``FlyOptions``), ``result`` (``FlightResult``), ``clock`` (``RealTimeClock``; the SITL's clocks
are in ``bundled``), ``clock_sync`` (vehicle clock offset, telemetry age), ``measurement``
(telemetry -> ``M_*`` rows, frame alignment), ``paths`` (approach and stop quintics, the start
altitude), ``flight_modes`` (PX4 / ArduPilot modes), ``vehicle_params`` (MAVLink parameter
protocol), ``recorder`` (telemetry -> ``VehicleTrace``), ``targets`` (``--connect`` URLs),
``bundled`` (the bundled SITL as default vehicles), ``live`` (the live view), ``cli``
(`formation fly`), ``bench`` (`formation bench loop`).  Only ``bundled`` (and the tests) import
``sitl``.
"""

from .craft import Craft, Status, Target
from .errors import FlightError
from .flight_phase import FlightPhase
from .options import FlyOptions
from .result import FlightResult
from .runner import Companion
from .setpoint_paths import SetpointPath
from .ticker import LoopTiming

__all__ = ["Companion", "Craft", "FlightError", "FlightPhase", "FlightResult", "FlyOptions", "LoopTiming",
           "SetpointPath", "Status", "Target"]
