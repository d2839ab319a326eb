"""Helpers of the SITL tests: free UDP ports, raw pymavlink clients, lockstep harnesses.

``Client`` is a plain pymavlink-over-UDP peer bound to a free port; ``Harness`` runs a Lockstep
``SitlServer`` whose vehicle i sends to client i, and advances time in short chunks, draining the
clients in between so that no telemetry is lost to a full socket buffer.
"""

from __future__ import annotations

import asyncio
import math
import socket
from collections.abc import Awaitable, Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sitl.server import SitlServer

LOOPBACK = "127.0.0.1"
GCS_SYSID = 255
GCS_COMPID = 190
PUMP_S = 0.02  # lockstep chunk between client drains


def free_port_block(count: int) -> int:
    """First of ``count`` consecutive UDP ports that are free on loopback right now."""
    for _ in range(200):
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind((LOOPBACK, 0))
        base = probe.getsockname()[1]
        probe.close()
        if base + count > 65535:
            continue
        held = []
        try:
            for port in range(base, base + count):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                held.append(s)
                s.bind((LOOPBACK, port))
            return base
        except OSError:
            continue
        finally:
            for s in held:
                s.close()
    raise RuntimeError(f"no block of {count} free UDP ports")


class Client:
    """A pymavlink UDP peer: sends to a vehicle, keeps every message (and datagram) it receives."""

    def __init__(self, port: int, sysid: int = GCS_SYSID, compid: int = GCS_COMPID) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind((LOOPBACK, port))
        self.sock.setblocking(False)
        self.port = port
        self.target: tuple[str, int] | None = None
        self.mav = mavlink.MAVLink(None, sysid, compid)
        self.received: list[Any] = []
        self.datagrams: list[bytes] = []

    def close(self) -> None:
        self.sock.close()

    def send(self, msg: Any) -> None:
        assert self.target is not None
        self.send_raw(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def send_raw(self, data: bytes) -> None:
        assert self.target is not None
        self.sock.sendto(data, self.target)

    def pull(self) -> None:
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            self.datagrams.append(data)
            parser = mavlink.MAVLink(None)
            self.received.extend(parser.parse_buffer(data) or [])

    def of_type(self, name: str) -> list[Any]:
        self.pull()
        return [m for m in self.received if m.get_type() == name]

    def last(self, name: str) -> Any:
        found = self.of_type(name)
        assert found, f"no {name} received"
        return found[-1]

    def clear(self) -> None:
        self.pull()
        self.received.clear()
        self.datagrams.clear()

    # --- message helpers ---------------------------------------------------------------------------

    def command_long(self, command: int, *params: float, confirmation: int = 0, target: int = 1) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.send(mavlink.MAVLink_command_long_message(target, 1, command, confirmation, *p))

    def set_param(self, name: str, value: float, param_type: int = mavlink.MAV_PARAM_TYPE_REAL32) -> None:
        self.send(mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, param_type))

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def attitude_target(self, q: Sequence[float], thrust: float, type_mask: int = 7,
                        rates: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        self.send(mavlink.MAVLink_set_attitude_target_message(0, 1, 1, type_mask, list(q), *rates, thrust))

    def position_target(self, type_mask: int, frame: int = mavlink.MAV_FRAME_LOCAL_NED,
                        pos: Sequence[float] = (0.0, 0.0, 0.0), vel: Sequence[float] = (0.0, 0.0, 0.0),
                        acc: Sequence[float] = (0.0, 0.0, 0.0), yaw: float = 0.0, yaw_rate: float = 0.0) -> None:
        self.send(mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, type_mask, *pos, *vel, *acc,
                                                                        yaw, yaw_rate))


# SET_POSITION_TARGET_LOCAL_NED type masks.
POSITION_ONLY = 0b1101_1111_1000  # x, y, z
POSITION_YAW = 0b1001_1111_1000  # x, y, z, yaw
VELOCITY_YAW_RATE = 0b0000_0101_1100_0111  # vx, vy, vz, yaw rate
VELOCITY_YAW = 0b0000_1001_1100_0111  # vx, vy, vz, yaw


def px4_mode_params(main: int, sub: int = 0) -> tuple[float, float, float]:
    return float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)


class Harness:
    """A started Lockstep server and one ``Client`` per vehicle (vehicle i sends to client i)."""

    def __init__(self, server: SitlServer, clients: list[Client]) -> None:
        self.server = server
        self.clients = clients
        for client, vehicle in zip(clients, server.vehicles, strict=True):
            client.target = (LOOPBACK, vehicle.local_port)

    @property
    def client(self) -> Client:
        return self.clients[0]

    @property
    def vehicle(self):  # the first vehicle
        return self.server.vehicles[0]

    def pull(self) -> None:
        for client in self.clients:
            client.pull()

    async def advance(self, seconds: float) -> None:
        remaining = self.server.clock.ticks_for(seconds)
        chunk = self.server.clock.ticks_for(PUMP_S)
        while remaining > 0:
            n = min(chunk, remaining)
            await self.server.step(n)
            self.pull()
            remaining -= n

    async def until(self, condition: Callable[[], bool], within_s: float, what: str = "condition",
                    during: Callable[[], None] | None = None) -> float:
        """Advance tick by tick until ``condition()`` holds; returns the simulation time it took.

        ``during`` runs before every tick (e.g. to stream setpoints).
        """
        start = self.server.now_s
        limit = self.server.clock.ticks_for(within_s)
        for _ in range(limit):
            if condition():
                return self.server.now_s - start
            if during is not None:
                during()
            await self.server.step()
            self.pull()
        assert condition(), f"{what} not reached within {within_s} s of simulation time"
        return self.server.now_s - start

    async def command(self, command: int, *params: float, client: int = 0, confirmation: int = 0) -> int:
        """Send a COMMAND_LONG to vehicle ``client``, run one tick, return the ACK's result."""
        c = self.clients[client]
        c.clear()
        c.command_long(command, *params, confirmation=confirmation, target=self.server.vehicles[client].sysid)
        await self.server.step()
        acks = [a for a in c.of_type("COMMAND_ACK") if a.command == command]
        assert len(acks) == 1, f"expected one ACK of {command}, got {acks}"
        return acks[0].result

    async def stream(self, send: Callable[[], None], seconds: float, rate_hz: float = 20.0) -> None:
        """Call ``send`` at ``rate_hz`` while advancing ``seconds``."""
        period = self.server.clock.ticks_for(1.0 / rate_hz)
        for k in range(self.server.clock.ticks_for(seconds)):
            if k % period == 0:
                send()
            await self.server.step()
            if k % period == 0:
                self.pull()

    async def arm_and_take_off(self, altitude: float = 2.5, client: int = 0) -> None:
        assert await self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, client=client) == mavlink.MAV_RESULT_ACCEPTED
        amsl = self.server.config.origin.alt_m + altitude
        result = await self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, amsl,
                                    client=client)
        assert result == mavlink.MAV_RESULT_ACCEPTED
        firmware = self.server.vehicles[client].firmware
        await self.until(lambda: firmware.mode.name == "AUTO_LOITER", 10.0, "takeoff")


HarnessFactory = Callable[..., Awaitable[Harness]]


async def wait_until(condition: Callable[[], bool], timeout: float, what: str = "condition") -> None:
    """Real-time modes: poll ``condition`` every 10 ms of wall time until it holds."""
    try:
        async with asyncio.timeout(timeout):
            while not condition():  # noqa: ASYNC110 -- an arbitrary predicate: nothing to wait on but time
                await asyncio.sleep(0.01)
    except TimeoutError:
        raise AssertionError(f"{what} not reached within {timeout} s") from None
