"""Handle for one vehicle ``(system_id, component_id)`` on a connection.

Keeps the latest telemetry, lets callers await state changes, runs commands
with the MAVLink command protocol, streams setpoints, watches the link and
estimates the link delay.  All waiting is event-driven: predicates are
re-evaluated whenever a message from the vehicle arrives or the link state
changes.

The handle is built in layers, one module each:

* :mod:`link.vehicle_state`: receiving -- telemetry, waits, link watch, TIMESYNC;
* :mod:`link.vehicle_commands`: commanding -- command protocol, arming, message
  rates, takeoff, flight modes;
* this module: setpoint streams, the :class:`Vehicle` itself and :func:`wait_vehicle`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from .connection import Connection
from .dialect import mavlink
from .setpoints import AttitudeStream, PositionStream, SetpointStream, VelocityFrame, VelocityStream
from .stats import VehicleStats
from .vehicle_commands import VehicleCommands

__all__ = ["Vehicle", "VehicleStats", "wait_vehicle"]

_Stream = TypeVar("_Stream", bound=SetpointStream)
Predicate = Callable[["Vehicle"], bool]


class Vehicle(VehicleCommands):
    """One remote vehicle on a :class:`~link.connection.Connection`.

    ``clock`` (seconds, default ``time.monotonic``) stamps received samples,
    drives link-loss detection and fills ``time_boot_ms`` of setpoints; a
    :class:`~link.clock.LinkClock` (``now()``, ``sleep()``) also runs every
    timer of the handle (command retries, TIMESYNC, setpoint re-sends, waits).  The
    link is considered lost after ``link_timeout_s`` without any message.
    """

    _streams: tuple[SetpointStream, ...] = ()  # the setpoint streams started here, stopped by close()

    def close(self) -> None:
        """Stop listening, streaming and watching, fail pending waits (the connection stays open)."""
        super().close()
        for stream in self._streams:
            stream.stop()

    # ------------------------------------------------------------ setpoints

    def stream_attitude(self, rate_hz: float) -> AttitudeStream:
        """SET_ATTITUDE_TARGET stream (see :class:`~link.setpoints.AttitudeStream`)."""
        return self._add_stream(AttitudeStream(self.connection, self.source, rate_hz, self._link_clock))

    def stream_velocity(self, rate_hz: float, frame: VelocityFrame = VelocityFrame.LOCAL_NED) -> VelocityStream:
        """SET_POSITION_TARGET_LOCAL_NED velocity stream in ``frame``."""
        return self._add_stream(VelocityStream(self.connection, self.source, rate_hz, self._link_clock, frame))

    def stream_position(self, rate_hz: float) -> PositionStream:
        """SET_POSITION_TARGET_LOCAL_NED position stream (LOCAL_NED)."""
        return self._add_stream(
            PositionStream(self.connection, self.source, rate_hz, self._link_clock, mavlink.MAV_FRAME_LOCAL_NED)
        )

    def _add_stream(self, stream: _Stream) -> _Stream:
        self._streams = (*(s for s in self._streams if s.running), stream)
        return stream


async def wait_vehicle(
    connection: Connection, *, timeout: float, system_id: int | None = None, **vehicle_options: Any
) -> Vehicle:
    """Wait for an autopilot HEARTBEAT (from ``system_id`` or anyone) and return a :class:`Vehicle` for its sender.

    ``vehicle_options`` go to the :class:`Vehicle` constructor.
    """
    heartbeat = await connection.wait_message(
        "HEARTBEAT",
        system_id=system_id,
        predicate=lambda message: message.autopilot != mavlink.MAV_AUTOPILOT_INVALID,
        timeout=timeout,
    )
    vehicle = Vehicle(connection, heartbeat.get_srcSystem(), heartbeat.get_srcComponent(), **vehicle_options)
    vehicle._handle_message(heartbeat)  # seed with the heartbeat that revealed it
    return vehicle
