"""A vehicle's second MAVLink link, PX4 SITL's GCS link: listen on 18570 + i, send to 14550.

PX4 SITL runs two MAVLink instances per vehicle: the API/offboard link (``-u 14580+i -o 14540+i``,
onboard mode: the companion's, ``SimVehicle.endpoint``) and the GCS link (``-u 18570+i -o 14550``,
normal mode, what QGroundControl listens to).  Each has its own stream set and answers on itself:

- telemetry at PX4's MAVLINK_MODE_NORMAL rates (``NORMAL_RATES_HZ``, ``mavlink_main.cpp``
  ``configure_streams_to_default``), scheduled on its own ``Streams``; SET_MESSAGE_INTERVAL
  received on this link changes this link's rates only;
- what arrives on it is handled by the same firmware, and the replies (COMMAND_ACK, PARAM_VALUE,
  requested messages) go out on it; STATUSTEXTs of failsafes go out on both links;
- every peer that talks on it is answered (``sitl.endpoint``).

The firmware has one encoder (one sequence and signing state) for both links: while it handles
this link's datagrams or emits this link's telemetry, its output and its ``streams`` are this
link's (``_speaking``).  No fault injection on this link.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from .endpoint import Address, UdpEndpoint
from .telemetry import MESSAGES, Streams

if TYPE_CHECKING:
    from .firmware import Firmware

GCS_LOCAL_BASE = 18570
GCS_REMOTE_PORT = 14550

# PX4's normal-mode rates [Hz] of the messages this SITL builds; the others are not streamed here.
NORMAL_RATES_HZ: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 0.1,
}


def normal_streams(tick_us: int) -> Streams:
    """A ``Streams`` with PX4's normal-mode rates (messages not in ``NORMAL_RATES_HZ`` off)."""
    streams = Streams(tick_us)
    for msg_id in MESSAGES:
        hz = NORMAL_RATES_HZ.get(msg_id)
        streams.set_interval(msg_id, -1 if hz is None else 1e6 / hz, 0)
    return streams


class FanOut:
    """A pymavlink output that writes every packet to several endpoints."""

    def __init__(self, *endpoints: UdpEndpoint) -> None:
        self._endpoints = endpoints

    def write(self, data: bytes) -> None:
        for endpoint in self._endpoints:
            endpoint.write(data)


class GcsLink:
    """The GCS link of one vehicle: its endpoint and its stream set."""

    def __init__(self, endpoint: UdpEndpoint, tick_us: int) -> None:
        self.endpoint = endpoint
        self.streams = normal_streams(tick_us)
        self.seq = 0  # this link's packet sequence (PX4: one per MAVLink instance; a shared one reads as loss)

    @contextlib.contextmanager
    def _speaking(self, fw: Firmware) -> Iterator[None]:
        api_output, api_streams, api_seq = fw.mav.file, fw.streams, fw.mav.seq
        fw.mav.file, fw.streams, fw.mav.seq = self.endpoint, self.streams, self.seq
        try:
            yield
        finally:
            self.seq = fw.mav.seq
            fw.mav.file, fw.streams, fw.mav.seq = api_output, api_streams, api_seq

    @contextlib.contextmanager
    def both_links(self, fw: Firmware) -> Iterator[None]:
        """Everything ``fw`` sends meanwhile goes out on both links (failsafe STATUSTEXTs)."""
        api_output = fw.mav.file
        fw.mav.file = FanOut(api_output, self.endpoint)
        try:
            yield
        finally:
            fw.mav.file = api_output

    def receive(self) -> None:
        self.endpoint.accept(self.endpoint.drain())

    def handle(self, fw: Firmware) -> None:
        """Deliver this link's datagrams to ``fw``; its replies go out on this link."""
        datagrams = self.endpoint.deliver()
        if datagrams:
            with self._speaking(fw):
                for datagram in datagrams:
                    fw.handle(datagram)

    def emit(self, fw: Firmware) -> None:
        """This link's telemetry that is due now."""
        due = self.streams.due(fw.clock.now_us)
        if due:
            with self._speaking(fw):
                fw.emit_telemetry(due)
        self.endpoint.flush()

    @property
    def remote(self) -> Address | None:
        return self.endpoint.remote
