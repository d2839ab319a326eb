"""PX4 SITL's two links per vehicle (API link and GCS link), each with its own stream set, and every peer
that talks on a link answered (Lockstep)."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as mavlink
from sitl_harness import LOOPBACK, Client, Harness, free_port_block

from sitl.clock import Lockstep
from sitl.gcs_link import NORMAL_RATES_HZ
from sitl.server import Ports, SitlConfig, SitlServer, parse_vehicle_spec
from sitl.telemetry import MESSAGES

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(60)]

SECONDS = 10.0


def counts(client: Client) -> Counter[str]:
    """Messages of each type the vehicle sent ``client``."""
    return Counter(m.get_type() for m in client.received if m.get_srcSystem() == 1)


async def two_link_harness(count: int = 1) -> tuple[Harness, list[Client]]:
    """Vehicles with both links; the API clients are the harness's, one GCS client per vehicle talks first."""
    base = free_port_block(2 * count)
    ports = Ports(
        remote_base=base,
        local_base=0,
        remote_host=LOOPBACK,
        bind_host=LOOPBACK,
        gcs=True,
        gcs_local_base=0,
        gcs_remote_port=0,
    )
    specs = [parse_vehicle_spec(f"quad:q{i}") for i in range(count)]
    server = SitlServer(specs, replace(SitlConfig(), clock=Lockstep(), ports=ports))
    await server.start()
    harness = Harness(server, [Client(base + i) for i in range(count)])
    gcs_clients = []
    for i, v in enumerate(server.vehicles):
        assert v.gcs is not None
        c = Client(base + count + i)
        c.target = (LOOPBACK, v.gcs.endpoint.local_address[1])
        c.heartbeat()  # a GCS talks first (PX4's GCS link would send to 14550)
        gcs_clients.append(c)
    return harness, gcs_clients


async def close(h: Harness, clients: list[Client]) -> None:
    await h.server.stop()
    for c in [*h.clients, *clients]:
        c.close()


async def test_each_link_streams_its_own_set_and_both_are_served_at_once() -> None:
    h, (gcs,) = await two_link_harness()
    try:
        h.client.target = (LOOPBACK, h.vehicle.local_port)
        h.client.heartbeat()
        await h.advance(SECONDS)
        gcs.pull()
        api_counts, gcs_counts = counts(h.client), counts(gcs)
        for msg_id, (_, hz) in MESSAGES.items():
            name = mavlink.mavlink_map[msg_id].msgname
            if hz > 0:  # the API link: the onboard rates
                assert api_counts[name] >= 0.9 * hz * SECONDS, (name, api_counts[name])
            gcs_hz = NORMAL_RATES_HZ.get(msg_id, 0.0)
            if gcs_hz >= 1.0 / SECONDS:  # the GCS link: PX4's normal-mode rates, nothing else
                expected = gcs_hz * SECONDS
                assert 0.9 * expected <= gcs_counts[name] <= 1.1 * expected + 1, (name, gcs_counts[name])
            elif gcs_hz == 0.0:
                assert gcs_counts[name] == 0, name
        assert api_counts["ATTITUDE"] > 5 * gcs_counts["ATTITUDE"]
    finally:
        await close(h, [gcs])


async def test_a_command_is_answered_on_the_link_it_came_from_and_rates_are_per_link() -> None:
    h, (gcs,) = await two_link_harness()
    try:
        h.client.target = (LOOPBACK, h.vehicle.local_port)
        h.client.heartbeat()
        await h.server.step()
        gcs.clear()
        h.client.clear()
        interval_us = 1e6 / 50.0
        gcs.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, interval_us)
        await h.server.step()
        assert [a.result for a in gcs.of_type("COMMAND_ACK")] == [mavlink.MAV_RESULT_ACCEPTED]
        assert h.client.of_type("COMMAND_ACK") == []  # not on the API link
        gcs.clear()
        h.client.clear()
        await h.advance(2.0)
        assert len(gcs.of_type("LOCAL_POSITION_NED")) >= 0.9 * 50 * 2.0  # the GCS link's rate changed ...
        assert len(h.client.of_type("LOCAL_POSITION_NED")) == pytest.approx(30 * 2.0, abs=2)  # ... the API link's not
        gcs.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await h.server.step()
        assert h.vehicle.firmware.armed and [a.result for a in gcs.of_type("COMMAND_ACK")][-1] == 0
    finally:
        await close(h, [gcs])


async def test_every_peer_that_talks_on_a_link_is_answered() -> None:
    h, (gcs,) = await two_link_harness()
    second = Client(free_port_block(1))
    try:
        for c in (h.client, second):
            c.target = (LOOPBACK, h.vehicle.local_port)
            c.heartbeat()
        await h.advance(2.0)
        second.pull()
        first_n, second_n = len(h.client.of_type("ATTITUDE")), len(second.of_type("ATTITUDE"))
        assert first_n >= 0.9 * 100 * 2.0 and second_n >= 0.9 * 100 * 2.0, (first_n, second_n)
        assert len(gcs.of_type("ATTITUDE")) >= 0.9 * 15 * 2.0
    finally:
        second.close()
        await close(h, [gcs])


async def test_a_failsafe_is_reported_on_both_links() -> None:
    h, (gcs,) = await two_link_harness()
    try:
        h.client.target = (LOOPBACK, h.vehicle.local_port)
        h.client.attitude_target((1, 0, 0, 0), 0.0)
        await h.server.step()
        h.client.command_long(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)  # OFFBOARD, then no more setpoints
        await h.advance(1.5)
        gcs.pull()
        for c in (h.client, gcs):
            assert any("offboard signal lost" in m.text for m in c.of_type("STATUSTEXT"))
    finally:
        await close(h, [gcs])


async def test_formation_sitl_gcs_link_option() -> None:
    import argparse

    from sitl import cli

    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    args = parser.parse_args(
        [
            "--vehicle",
            "quad:a",
            "--vehicle",
            "quad:b",
            "--gcs-link",
            "--gcs-base-port",
            "0",
            "--local-base-port",
            "0",
            "--base-port",
            "0",
        ]
    )
    server = cli.build_server(args)
    assert server.config.ports.gcs and server.config.ports.gcs_remote() == ("127.0.0.1", 14550)
    assert all(v.gcs is not None for v in server.vehicles)
    plain = cli.build_server(parser.parse_args(["--vehicle", "quad:a"]))
    assert plain.vehicles[0].gcs is None  # opt-in: the fixed ports 18570+i stay free otherwise
