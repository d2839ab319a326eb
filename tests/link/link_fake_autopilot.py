"""A small fake autopilot for the link tests, written on raw pymavlink (independent of ``link``).

It speaks over UDP, a TCP server or a pseudo-terminal, sends HEARTBEATs,
answers COMMAND_LONG / COMMAND_INT with scripted ACK behaviour, answers
TIMESYNC, applies arming and DO_SET_MODE, records everything it receives and
lets tests await received messages.
"""

from __future__ import annotations

import asyncio
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

LOOPBACK = "127.0.0.1"
WAIT_TIMEOUT_S = 5.0


@dataclass
class AckScript:
    """How the fake answers one command id.

    The first ``drop_first`` requests get no answer; later ones get every
    result of ``results`` in order, all but the last immediately and the last
    after ``final_delay_s``.
    """

    drop_first: int = 0
    results: tuple[int, ...] = (mavlink.MAV_RESULT_ACCEPTED,)
    progress: int = 42
    final_delay_s: float = 0.0
    requests_seen: int = field(default=0, init=False)


class FakeAutopilot:
    """Fake vehicle ``system_id/component_id``; start it with one of the ``start_*`` methods."""

    def __init__(
        self,
        *,
        system_id: int = 1,
        component_id: int = 1,
        autopilot: int = mavlink.MAV_AUTOPILOT_PX4,
        vehicle_type: int = mavlink.MAV_TYPE_QUADROTOR,
        heartbeat_hz: float = 20.0,
        boot_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.autopilot = autopilot
        self.vehicle_type = vehicle_type
        self.armed = False
        self.custom_mode = 0
        self.ack_scripts: dict[int, AckScript] = {}
        self.received: list[Any] = []
        self.remote: tuple[str, int] | None = None
        self._heartbeat_hz = heartbeat_hz
        self._boot_clock = boot_clock
        self._boot_origin = boot_clock()
        self._encoders: dict[int, Any] = {}
        self._decoder = mavlink.MAVLink(None)
        self._decoder.robust_parsing = True
        self._arrival = asyncio.Event()
        self._output: Callable[[bytes], None] | None = None
        self._closers: list[Callable[[], None]] = []
        self._timers: list[asyncio.TimerHandle] = []
        self._heartbeat_task: asyncio.Task[None] | None = None

    # ----------------------------------------------------------- wiring

    async def start_udp(self, remote: tuple[str, int] | None = None) -> tuple[str, int]:
        """Bind 127.0.0.1:0; send to ``remote`` (or to whoever talks first). Returns the bound address."""
        loop = asyncio.get_running_loop()
        fake = self

        class Protocol(asyncio.DatagramProtocol):
            def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
                if fake.remote is None:
                    fake.remote = addr
                fake._feed(data)

        transport, _ = await loop.create_datagram_endpoint(Protocol, local_addr=(LOOPBACK, 0))
        self.remote = remote
        self._output = lambda data: transport.sendto(data, self.remote) if self.remote is not None else None
        self._closers.append(transport.close)
        self._start_heartbeat()
        host, port = transport.get_extra_info("sockname")
        return str(host), int(port)

    async def start_tcp_server(self) -> int:
        """Listen on 127.0.0.1:0 for one TCP client; returns the port."""
        loop = asyncio.get_running_loop()
        fake = self

        class Protocol(asyncio.Protocol):
            def connection_made(self, transport: asyncio.BaseTransport) -> None:
                assert isinstance(transport, asyncio.Transport)
                fake._output = transport.write
                fake._closers.append(transport.close)

            def data_received(self, data: bytes) -> None:
                fake._feed(data)

        server = await loop.create_server(Protocol, LOOPBACK, 0)
        self._closers.append(server.close)
        self._start_heartbeat()
        return int(server.sockets[0].getsockname()[1])

    async def start_pty(self) -> str:
        """Serve on the master side of a new pseudo-terminal; returns the slave device path."""
        loop = asyncio.get_running_loop()
        master, slave = os.openpty()
        os.set_blocking(master, False)
        loop.add_reader(master, self._read_pty, master)

        def write(data: bytes) -> None:
            os.write(master, data)

        def close() -> None:
            loop.remove_reader(master)
            os.close(master)
            os.close(slave)

        self._output = write
        self._closers.append(close)
        self._start_heartbeat()
        return os.ttyname(slave)

    def _read_pty(self, master: int) -> None:
        try:
            data = os.read(master, 4096)
        except BlockingIOError:
            return
        self._feed(data)

    async def close(self) -> None:
        for timer in self._timers:
            timer.cancel()
        self.stop_heartbeat()
        if self._heartbeat_task is not None:
            await asyncio.gather(self._heartbeat_task, return_exceptions=True)
        for close in reversed(self._closers):
            close()
        self._output = None

    # ----------------------------------------------------------- sending

    def pack(self, message: Any, *, system_id: int | None = None) -> bytes:
        """Encode as ``system_id`` (default: ours), each system with its own sequence counter."""
        source = system_id if system_id is not None else self.system_id
        encoder = self._encoders.get(source)
        if encoder is None:
            encoder = self._encoders[source] = mavlink.MAVLink(None, source, self.component_id)
        packet: bytes = message.pack(encoder)
        encoder.seq = (encoder.seq + 1) % 256
        return packet

    def skip_sequence(self, count: int) -> None:
        """Pretend ``count`` of our messages were lost on the way."""
        encoder = self._encoders.setdefault(self.system_id, mavlink.MAVLink(None, self.system_id, self.component_id))
        encoder.seq = (encoder.seq + count) % 256

    def send(self, message: Any, *, system_id: int | None = None) -> bytes:
        packet = self.pack(message, system_id=system_id)
        self.send_raw(packet)
        return packet

    def send_raw(self, data: bytes) -> None:
        if self._output is not None:
            self._output(data)

    def heartbeat_message(self) -> Any:
        base_mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
        )
        return mavlink.MAVLink_heartbeat_message(
            self.vehicle_type, self.autopilot, base_mode, self.custom_mode, mavlink.MAV_STATE_STANDBY, 3
        )

    def _start_heartbeat(self) -> None:
        if self._heartbeat_hz > 0:
            self._heartbeat_task = asyncio.get_running_loop().create_task(self._heartbeats(1.0 / self._heartbeat_hz))

    async def _heartbeats(self, period_s: float) -> None:
        while True:
            self.send(self.heartbeat_message())
            await asyncio.sleep(period_s)

    def stop_heartbeat(self) -> None:
        if self._heartbeat_task is not None:
            self._heartbeat_task.cancel()

    def boot_time_ns(self) -> int:
        return round((self._boot_clock() - self._boot_origin) * 1e9)

    # ----------------------------------------------------------- receiving

    async def wait_received(
        self, message_type: str, count: int = 1, predicate: Callable[[Any], bool] | None = None
    ) -> list[Any]:
        """Every received ``message_type`` message (matching ``predicate``) once there are ``count`` of them."""
        async with asyncio.timeout(WAIT_TIMEOUT_S):
            while True:
                found = [
                    m for m in self.received if m.get_type() == message_type and (predicate is None or predicate(m))
                ]
                if len(found) >= count:
                    return found
                self._arrival.clear()
                await self._arrival.wait()

    def received_of(self, message_type: str) -> list[Any]:
        return [m for m in self.received if m.get_type() == message_type]

    def _feed(self, data: bytes) -> None:
        for message in self._decoder.parse_buffer(data) or []:
            if message.get_type() in ("BAD_DATA", "UNKNOWN"):
                continue
            self.received.append(message)
            self._handle(message)
        self._arrival.set()

    def _handle(self, message: Any) -> None:
        message_type = message.get_type()
        if message_type in ("COMMAND_LONG", "COMMAND_INT") and message.target_system == self.system_id:
            self._answer_command(message)
        elif message_type == "TIMESYNC" and message.tc1 == 0:
            self.send(mavlink.MAVLink_timesync_message(self.boot_time_ns(), message.ts1))

    def _answer_command(self, command: Any) -> None:
        script = self.ack_scripts.setdefault(command.command, AckScript())
        script.requests_seen += 1
        if script.requests_seen <= script.drop_first:
            return
        *immediate, final = script.results
        for result in immediate:
            self._ack(command, result, script.progress)
        if script.final_delay_s > 0:
            self._timers.append(
                asyncio.get_running_loop().call_later(script.final_delay_s, self._ack, command, final, 0)
            )
        else:
            self._ack(command, final, 0)

    def _ack(self, command: Any, result: int, progress: int) -> None:
        if result == mavlink.MAV_RESULT_ACCEPTED:
            self._apply(command)
        source = command.get_srcSystem(), command.get_srcComponent()
        self.send(mavlink.MAVLink_command_ack_message(command.command, result, progress, 0, *source))
        if result == mavlink.MAV_RESULT_ACCEPTED:
            self.send(self.heartbeat_message())

    def _apply(self, command: Any) -> None:
        if command.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = command.param1 == 1
        elif command.command == mavlink.MAV_CMD_DO_SET_MODE:
            if self.autopilot == mavlink.MAV_AUTOPILOT_PX4:
                self.custom_mode = (int(command.param2) << 16) | (int(command.param3) << 24)
            else:
                self.custom_mode = int(command.param2)
