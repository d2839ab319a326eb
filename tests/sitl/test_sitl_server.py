"""Building servers from missions and specs, port conventions, clean start/stop."""

from __future__ import annotations

import asyncio
import socket

import pytest
from sitl_harness import LOOPBACK, Client, free_port_block

from autopilot.mission import load_mission
from autopilot.sitl_specs import sitl_config, sitl_server
from sitl.clock import Lockstep
from sitl.server import Ports, SitlConfig, SitlServer, VehicleSpec, parse_vehicle_spec

pytestmark = pytest.mark.timeout(30)


def test_parse_vehicle_spec() -> None:
    assert parse_vehicle_spec("quad:leader") == VehicleSpec("leader", "quad")
    assert parse_vehicle_spec("rover:ugv-1") == VehicleSpec("ugv-1", "rover")
    for bad in ("plane:x", "quad", "quad:", "quad:a b", ":x"):
        with pytest.raises(ValueError):
            parse_vehicle_spec(bad)


def test_px4_multi_vehicle_port_convention() -> None:
    ports = Ports()
    assert [ports.local(i) for i in range(2)] == [("0.0.0.0", 14580), ("0.0.0.0", 14581)]
    assert [ports.remote(i) for i in range(2)] == [("127.0.0.1", 14540), ("127.0.0.1", 14541)]
    assert Ports(local_base=0).local(3) == ("0.0.0.0", 0)


def test_server_from_a_mission_has_its_vehicles_in_leader_first_order_on_the_ground() -> None:
    mission = load_mission("missions/paper-spiral.toml")
    server = sitl_server(mission)
    assert [(v.name, v.spec.kind, v.sysid) for v in server.vehicles] == [
        ("leader", "quad", 1), ("f1", "quad", 2), ("f2", "quad", 3), ("ugv", "rover", 4)]
    assert server.vehicle("f1").model.position_ned == (-2.0, -2.0, 0.0)  # behind-left of the leader
    assert server.vehicle("ugv").model.position_ned == (-3.0, 0.0, 0.0)
    assert server.vehicle("leader").firmware.params["SIM_UNCERT_ON"] == 1
    assert server.vehicle("leader").firmware.params["MPC_TILTMAX_AIR"] == pytest.approx(49.847, abs=1e-3)
    assert server.vehicle("ugv").endpoint.default_remote == ("127.0.0.1", 14543)


def test_bad_server_arguments() -> None:
    with pytest.raises(ValueError, match="at least one"):
        SitlServer([])
    with pytest.raises(ValueError, match="unique"):
        SitlServer([parse_vehicle_spec("quad:a"), parse_vehicle_spec("rover:a")])


@pytest.mark.asyncio
async def test_start_and_stop_leave_no_task_and_no_socket() -> None:
    base = free_port_block(2)
    config = SitlConfig(ports=Ports(remote_base=base, local_base=base, bind_host=LOOPBACK))
    server = SitlServer([parse_vehicle_spec("quad:a"), parse_vehicle_spec("quad:b")], config)
    async with server:
        assert [v.local_port for v in server.vehicles] == [base, base + 1]
        assert len(asyncio.all_tasks()) == 2  # this test and the clock
    assert [t for t in asyncio.all_tasks() if t is not asyncio.current_task()] == []
    for port in (base, base + 1):  # both ports are free again
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind((LOOPBACK, port))
        probe.close()


@pytest.mark.asyncio
async def test_with_remote_base_0_a_vehicle_is_silent_until_a_peer_talks() -> None:
    config = SitlConfig(clock=Lockstep(), ports=Ports(remote_base=0, local_base=0, bind_host=LOOPBACK))
    async with SitlServer([parse_vehicle_spec("quad:a")], config) as server:
        vehicle = server.vehicle("a")
        client = Client(free_port_block(1))
        try:
            client.target = (LOOPBACK, vehicle.local_port)
            await server.advance(0.1)
            assert vehicle.remote is None and vehicle.endpoint.stats.tx_datagrams == 0
            client.heartbeat()
            await server.advance(0.1)
            assert vehicle.remote == (LOOPBACK, client.port) and len(client.of_type("ATTITUDE")) == 10
        finally:
            client.close()


@pytest.mark.asyncio
async def test_a_port_in_use_fails_start_without_leaking_the_others() -> None:
    base = free_port_block(2)
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind((LOOPBACK, base + 1))
    try:
        config = SitlConfig(clock=Lockstep(), ports=Ports(remote_base=base, local_base=base, bind_host=LOOPBACK))
        server = SitlServer([parse_vehicle_spec("quad:a"), parse_vehicle_spec("quad:b")], config)
        with pytest.raises(OSError):
            await server.start()
        probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        probe.bind((LOOPBACK, base))  # the first vehicle's socket was closed again
        probe.close()
    finally:
        blocker.close()


def test_config_from_mission_carries_its_plant_disturbance_and_seed() -> None:
    config = sitl_config(load_mission("missions/paper-spiral.toml"), seed=5)
    assert config.plant.parametric_uncertainty and config.disturbance.paper and config.seed == 5
    assert SitlConfig().plant.parametric_uncertainty is False and SitlConfig().disturbance.paper is False
