"""Clock modes: Lockstep determinism, the network-lockstep contract, real time with speedup."""

from __future__ import annotations

import asyncio
import math
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import LOOPBACK, Client, HarnessFactory, free_port_block, px4_mode_params

from autopilot.control.rotation import euler_to_quaternion
from autopilot.mission import load_mission
from autopilot.sitl_specs import sitl_config, vehicle_specs
from sitl.clock import NetworkLockstep, RealTime
from sitl.faults import Faults, LinkFaults
from sitl.server import Ports, SitlConfig, SitlServer, parse_vehicle_spec

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(60)]

MISSION = "missions/paper-spiral.toml"
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
HOVER = 0.5


async def scripted_flight(make: HarnessFactory) -> list[list[bytes]]:
    """Arm everything, take off, fly attitude setpoints under link faults; every datagram received."""
    mission = load_mission(MISSION)
    faults = LinkFaults.both(Faults(loss=0.1, duplicate=0.05, latency_s=0.004, jitter_s=0.004, reorder=0.05))
    h = await make(vehicle_specs(mission), base=sitl_config(mission), faults=faults, seed=11)
    for k, client in enumerate(h.clients):
        client.command_long(ARM, 1, target=k + 1)
        client.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan, target=k + 1)
    await h.advance(2.0)
    for step in range(300):
        for k, client in enumerate(h.clients):
            client.attitude_target(euler_to_quaternion(0.0, -0.05 * (k % 2), 0.0), HOVER + 0.05)
            if step == 150:
                client.command_long(mavlink.MAV_CMD_DO_SET_MODE, *px4_mode_params(6), target=k + 1)
        await h.server.step(2)
        h.pull()
    return [client.datagrams for client in h.clients]


async def test_lockstep_is_deterministic(harness_factory: HarnessFactory) -> None:
    first = await scripted_flight(harness_factory)
    second = await scripted_flight(harness_factory)
    assert [len(d) for d in first] == [len(d) for d in second] and all(len(d) > 500 for d in first)
    assert first == second


async def test_lockstep_seed_changes_the_faults(harness_factory: HarnessFactory) -> None:
    runs = []
    for seed in (1, 2):
        h = await harness_factory(faults=LinkFaults(downlink=Faults(loss=0.2)), seed=seed)
        await h.advance(0.5)
        runs.append(h.client.datagrams)
    assert runs[0] != runs[1]


async def test_lockstep_time_stands_still_between_advances(harness_factory: HarnessFactory) -> None:
    h = await harness_factory()
    await h.advance(0.1)
    h.client.clear()
    await asyncio.sleep(0.05)  # wall time passes; simulation time does not
    h.pull()
    assert h.server.now_s == pytest.approx(0.1) and h.client.datagrams == []
    running = asyncio.create_task(h.server.advance(0.1))
    await asyncio.sleep(0)  # one loop iteration: the task runs its first tick and yields
    with pytest.raises(RuntimeError, match="already running"):
        await h.server.advance(0.1)
    await running


async def recv_until(client: Client, predicate, timeout: float = 5.0):
    """Receive (awaiting the socket) until a message satisfies ``predicate``; returns it."""
    loop = asyncio.get_running_loop()
    async with asyncio.timeout(timeout):
        while True:
            data = await loop.sock_recv(client.sock, 65535)
            client.datagrams.append(data)
            for msg in mavlink.MAVLink(None).parse_buffer(data) or []:
                client.received.append(msg)
                if predicate(msg):
                    return msg


def frame_marker(msg) -> bool:
    return msg.get_type() == "SYSTEM_TIME"


async def network_server(n: int, frame_s: float = 0.01, keepalive_s: float = 1.0) -> tuple[SitlServer, list[Client]]:
    base = free_port_block(n)
    clients = [Client(base + i) for i in range(n)]
    config = SitlConfig(clock=NetworkLockstep(frame_s, keepalive_s),
                        ports=Ports(remote_base=base, local_base=0, bind_host=LOOPBACK))
    server = SitlServer([parse_vehicle_spec(f"quad:v{i}") for i in range(n)], config)
    await server.start()
    for client, vehicle in zip(clients, server.vehicles, strict=True):
        client.target = (LOOPBACK, vehicle.local_port)
    return server, clients


async def network_companion_run(frames: int) -> list[bytes]:
    server, clients = await network_server(1)
    (client,) = clients
    try:
        marker = await recv_until(client, frame_marker)
        assert marker.time_boot_ms == 0
        client.command_long(ARM, 1)
        for k in range(frames):
            client.attitude_target((1, 0, 0, 0), HOVER + 0.1)
            marker = await recv_until(client, frame_marker)
            assert marker.time_boot_ms == 10 * (k + 1)  # one frame per setpoint round
        assert server.stats.lockstep_frames == frames and server.now_s == pytest.approx(0.01 * frames)
        return client.datagrams
    finally:
        await server.stop()
        client.close()


async def test_network_lockstep_advances_one_frame_per_setpoint_and_is_deterministic() -> None:
    first = await network_companion_run(150)
    second = await network_companion_run(150)
    assert first == second


async def test_network_lockstep_waits_for_every_vehicle_and_keeps_extra_setpoints() -> None:
    server, (a, b) = await network_server(2)
    try:
        await recv_until(b, frame_marker)
        for _ in range(3):
            a.attitude_target((1, 0, 0, 0), HOVER)
        b.attitude_target((1, 0, 0, 0), HOVER)
        assert (await recv_until(b, frame_marker)).time_boot_ms == 10
        assert server.stats.lockstep_frames == 1  # a's two other setpoints wait for b's
        b.attitude_target((1, 0, 0, 0), HOVER)
        assert (await recv_until(b, frame_marker)).time_boot_ms == 20
        b.attitude_target((1, 0, 0, 0), HOVER)
        assert (await recv_until(b, frame_marker)).time_boot_ms == 30
        assert server.stats.lockstep_frames == 3
    finally:
        await server.stop()
        a.close()
        b.close()


async def test_network_lockstep_repeats_the_boot_heartbeat_until_the_first_setpoint() -> None:
    server, (client,) = await network_server(1, keepalive_s=0.05)
    try:
        heartbeats = []
        while len(heartbeats) < 3:
            heartbeats.append(await recv_until(client, lambda m: m.get_type() == "HEARTBEAT"))
        assert server.now_s == 0.0
        packed = [bytes(hb.get_msgbuf()) for hb in heartbeats[1:]]
        assert packed[0] == packed[1]  # identical bytes: time stands still
    finally:
        await server.stop()
        client.close()


async def test_real_time_runs_at_speedup() -> None:
    base = free_port_block(1)
    client = Client(base)
    config = SitlConfig(clock=RealTime(speedup=4.0), ports=Ports(remote_base=base, local_base=0, bind_host=LOOPBACK))
    server = SitlServer([parse_vehicle_spec("quad:a")], config)
    wall0 = time.monotonic()
    await server.start()
    try:
        for _ in range(3):  # t = 0, 1, 2 s
            await recv_until(client, lambda m: m.get_type() == "HEARTBEAT")
        wall = time.monotonic() - wall0
        assert server.now_s >= 2.0
        assert 0.4 < wall < 1.5  # 2 s of simulation at x4
        assert server.stats.dropped_ticks == 0
        with pytest.raises(RuntimeError):
            await server.advance(0.1)
    finally:
        await server.stop()
        client.close()
