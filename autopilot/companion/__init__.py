"""The asyncio companion: `formation fly` flies a mission's formation over MAVLink (docs/fly.md).

Modules: ``runner`` (``Companion``: the phases, the loop ticker, the policies; ``FlyOptions``,
``Target``, ``FlightResult``), ``clock`` (``RealTimeClock``; the SITL's clocks are in ``bundled``),
``clock_sync`` (vehicle clock offset, telemetry age), ``measurement`` (telemetry -> ``M_*`` rows,
frame alignment), ``paths`` (approach and stop quintics, the start altitude), ``flight_modes``
(PX4 / ArduPilot modes), ``params``, ``recorder`` (telemetry -> ``VehicleTrace``), ``targets``
(``--connect`` URLs), ``bundled`` (the bundled SITL as default vehicles), ``live`` (the live
view), ``cli`` (`formation fly`), ``bench`` (`formation bench loop`).  Only ``bundled`` (and the
tests) import ``sitl``.
"""
