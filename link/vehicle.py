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

import asyncio
from collections.abc import Callable
from typing import Any, TypeVar

from .connection import Connection
from .dialect import MAVLinkMessage, mavlink
from .errors import LinkError, LinkTimeout
from .heartbeats import mavlink_version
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
    """Bind to the autopilot on ``connection`` (``system_id``'s, or the only one) and return its :class:`Vehicle`.

    The vehicle is the sender of an autopilot HEARTBEAT in MAVLink 2 that is confirmed by a second
    one from the same ids and the same address with the same autopilot and MAV_TYPE.  The handle is
    bound to those ids, that address (setpoints and commands go there only; messages claiming the
    ids from elsewhere are ignored) and that identity (see :mod:`link.heartbeats`).  Raises
    :class:`LinkError` if a second autopilot -- other ids, or the same ids from another address --
    is heard before the binding is confirmed (add ``system_id``, or find the impostor), and
    :class:`LinkTimeout` after ``timeout`` seconds.  ``vehicle_options`` go to the :class:`Vehicle`
    constructor.
    """
    binding = _Binding(connection, system_id)
    with connection.subscribe(binding.on_message, system_id=system_id):
        try:
            async with asyncio.timeout(timeout):
                first, second, peer = await binding.future
        except TimeoutError:
            raise LinkTimeout(f"connection {connection.url}", "autopilot HEARTBEAT", timeout) from None
    vehicle = Vehicle(connection, first.get_srcSystem(), first.get_srcComponent(), peer=peer, **vehicle_options)
    for heartbeat in (first, second):  # seed with the heartbeats that revealed it
        vehicle._receive(heartbeat)
    return vehicle


_Identity = tuple[int, int, Any, int, int]  # system, component, peer, autopilot, MAV_TYPE


class _Binding:
    """Autopilot HEARTBEATs heard on a connection until one sender is confirmed (or two compete)."""

    def __init__(self, connection: Connection, system_id: int | None) -> None:
        self._connection = connection
        self._system_id = system_id
        self._first: tuple[_Identity, MAVLinkMessage] | None = None
        self.future: asyncio.Future[tuple[MAVLinkMessage, MAVLinkMessage, Any]] = connection.create_future()

    def on_message(self, message: MAVLinkMessage) -> None:
        if (self.future.done() or message.get_type() != "HEARTBEAT" or mavlink_version(message) != 2
                or message.autopilot == mavlink.MAV_AUTOPILOT_INVALID):
            return
        peer = self._connection.current_peer
        identity = (message.get_srcSystem(), message.get_srcComponent(), peer, message.autopilot, message.type)
        if self._first is None:
            self._first = identity, message
        elif identity == self._first[0]:
            self.future.set_result((self._first[1], message, peer))
        else:
            which = "another autopilot" if identity[:2] != self._first[0][:2] else "the same ids from elsewhere"
            self.future.set_exception(LinkError(
                f"{self._connection.url}: autopilot HEARTBEATs from {self._describe(self._first[0])} and "
                f"{self._describe(identity)} ({which}): cannot tell which one to bind"
                + ("; name the vehicle's system id" if self._system_id is None else "")))

    @staticmethod
    def _describe(identity: _Identity) -> str:
        system, component, peer, autopilot, vehicle_type = identity
        where = f" at {peer[0]}:{peer[1]}" if peer else ""
        return f"{system}/{component}{where} (autopilot {autopilot}, type {vehicle_type})"
