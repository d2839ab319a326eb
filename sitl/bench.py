"""``formation bench sitl``: the SITL with four vehicles in real time, then faster and faster.

Stage 1 runs three quadrotors (armed, taking off, holding) and a rover at x1 and reports the
achieved physics rate per vehicle, the telemetry rate of every message as a client receives it,
and the CPU the process used.  Then the speedup doubles until the simulation cannot keep up
(achieved < 90 % of requested); the maximum achieved speedup is reported.  Clients run in the
same process (their CPU counts too).
"""

from __future__ import annotations

import argparse
import asyncio
import math
import sys
from collections import Counter
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink
from rich.console import Console
from rich.table import Table

from .clock import RealTime, WallClock
from .server import Ports, SitlConfig, SitlServer, parse_vehicle_spec
from .telemetry import MESSAGES
from .vehicle_model import PHYSICS_HZ

VEHICLES = ("quad:q1", "quad:q2", "quad:q3", "rover:r1")
KEEP_UP = 0.9  # achieved / requested speedup below which the simulation no longer keeps up


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=5.0, help="wall time of each stage (default 5)")
    parser.add_argument("--max-speedup", type=float, default=128.0, help="stop doubling here (default 128)")
    parser.add_argument("--tick-ms", type=int, default=2, help="simulation tick (default 2 ms)")


class _Receiver(asyncio.DatagramProtocol):
    """Counts the MAVLink 2 message ids a client receives, without decoding the payloads."""

    def __init__(self) -> None:
        self.counts: Counter[int] = Counter()

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        if len(data) >= 10 and data[0] == mavlink.PROTOCOL_MARKER_V2:
            self.counts[data[7] | data[8] << 8 | data[9] << 16] += 1


@dataclass(frozen=True)
class Stage:
    requested: float
    wall_s: float
    sim_s: float
    cpu_s: float
    dropped_ticks: int
    telemetry: list[Counter[int]]  # per vehicle: messages received during the stage

    @property
    def achieved(self) -> float:
        return self.sim_s / self.wall_s

    @property
    def physics_hz(self) -> float:
        return self.sim_s * PHYSICS_HZ / self.wall_s

    @property
    def cpu_percent(self) -> float:
        return 100.0 * self.cpu_s / self.wall_s


async def run_stage(speedup: float, seconds: float, tick_s: float, wall: WallClock) -> Stage:
    """Serve VEHICLES at ``speedup`` for ``seconds`` of wall time, a counting client on each."""
    loop = asyncio.get_running_loop()
    ports = Ports(remote_base=0, local_base=0, bind_host="127.0.0.1")  # silent until its client talks
    config = SitlConfig(clock=RealTime(speedup), tick_s=tick_s, ports=ports)
    async with SitlServer([parse_vehicle_spec(v) for v in VEHICLES], config, wall) as server:
        clients = []
        for v in server.vehicles:
            transport, receiver = await loop.create_datagram_endpoint(_Receiver, local_addr=("127.0.0.1", 0),
                                                                      remote_addr=("127.0.0.1", v.local_port))
            clients.append((transport, receiver))
            mav = mavlink.MAVLink(None, 255, 190)
            for msg in (mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, 0, 0, 0, 0, 3),
                        mavlink.MAVLink_command_long_message(v.sysid, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                             1, 0, 0, 0, 0, 0, 0),
                        mavlink.MAVLink_command_long_message(v.sysid, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0,
                                                             math.nan, math.nan, math.nan, math.nan)):
                transport.sendto(msg.pack(mav))
                mav.seq += 1
        await asyncio.sleep(0.5)  # every vehicle has a peer, every stream runs
        wall0, cpu0, sim0, dropped0 = wall.monotonic(), wall.process_time(), server.now_s, server.stats.dropped_ticks
        counts0 = [receiver.counts.copy() for _, receiver in clients]
        await asyncio.sleep(seconds)
        stage = Stage(speedup, wall.monotonic() - wall0, server.now_s - sim0, wall.process_time() - cpu0,
                      server.stats.dropped_ticks - dropped0,
                      [receiver.counts - before for (_, receiver), before in zip(clients, counts0, strict=True)])
        for transport, _ in clients:
            transport.close()
    return stage


def _telemetry_table(stage: Stage) -> Table:
    table = Table(title=f"Telemetry received per vehicle at x{stage.requested:g} (mean of {len(VEHICLES)} clients)")
    for column in ("message", "PX4 default [Hz]", "received [Hz wall]", "per sim second [Hz]"):
        table.add_column(column, justify="right" if column != "message" else "left")
    for msg_id, (_, hz) in MESSAGES.items():
        received = sum(c[msg_id] for c in stage.telemetry) / len(stage.telemetry)
        if hz == 0.0 and not received:
            continue
        name = mavlink.mavlink_map[msg_id].msgname
        table.add_row(name, f"{hz:g}", f"{received / stage.wall_s:.1f}", f"{received / stage.sim_s:.1f}")
    return table


def _sweep_table(stages: list[Stage]) -> Table:
    table = Table(title=f"Speedup sweep, {len(VEHICLES)} vehicles")
    for column in ("requested", "achieved", "physics per vehicle [Hz]", "CPU [%]", "dropped ticks"):
        table.add_column(column, justify="right")
    for s in stages:
        table.add_row(f"x{s.requested:g}", f"x{s.achieved:.2f}", f"{s.physics_hz:.0f}", f"{s.cpu_percent:.0f}",
                      str(s.dropped_ticks))
    return table


async def bench(seconds: float, max_speedup: float, tick_s: float, console: Console) -> list[Stage]:
    wall = WallClock()
    stages = [await run_stage(1.0, seconds, tick_s, wall)]
    console.print(_telemetry_table(stages[0]))
    speedup = 2.0
    while speedup <= max_speedup and stages[-1].achieved >= KEEP_UP * stages[-1].requested:
        stages.append(await run_stage(speedup, seconds, tick_s, wall))
        speedup *= 2.0
    console.print(_sweep_table(stages))
    console.print(f"maximum speedup reached: x{max(s.achieved for s in stages):.1f}")
    return stages


def run(args: argparse.Namespace) -> int:
    for flag, ok in (("--seconds", args.seconds > 0.0), ("--max-speedup", args.max_speedup >= 1.0),
                     ("--tick-ms", args.tick_ms >= 1)):
        if not ok:
            print(f"formation bench sitl: {flag}: value out of range", file=sys.stderr)
            return 2
    asyncio.run(bench(args.seconds, args.max_speedup, args.tick_ms / 1000.0, Console()))
    return 0
