"""Fixtures of the SITL tests: Lockstep servers with one raw pymavlink client per vehicle."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Sequence
from dataclasses import replace
from typing import Any

import pytest_asyncio
from sitl_harness import LOOPBACK, Client, Harness, HarnessFactory, free_port_block

from sitl.clock import Lockstep
from sitl.server import Ports, SitlConfig, SitlServer, VehicleSpec, parse_vehicle_spec


def leaked_tasks() -> list[asyncio.Task[Any]]:
    return [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]


@pytest_asyncio.fixture
async def harness_factory() -> AsyncIterator[HarnessFactory]:
    """``await make(["quad:a", ...], base=SitlConfig, **fields)`` -> started Lockstep ``Harness``."""
    made: list[Harness] = []

    async def make(vehicles: Sequence[str | VehicleSpec] = ("quad:a",), base: SitlConfig | None = None,
                   **overrides: Any) -> Harness:
        specs = [parse_vehicle_spec(v) if isinstance(v, str) else v for v in vehicles]
        port = free_port_block(len(specs))
        clients = [Client(port + i) for i in range(len(specs))]
        cfg = replace(base or SitlConfig(), **overrides, clock=Lockstep(),
                      ports=Ports(remote_base=port, local_base=0, remote_host=LOOPBACK, bind_host=LOOPBACK))
        server = SitlServer(specs, cfg)
        await server.start()
        harness = Harness(server, clients)
        made.append(harness)
        return harness

    yield make
    for harness in made:
        await harness.server.stop()
        for client in harness.clients:
            client.close()
    assert leaked_tasks() == []


@pytest_asyncio.fixture
async def quad(harness_factory: HarnessFactory) -> Harness:
    return await harness_factory(["quad:a"])


@pytest_asyncio.fixture
async def rover(harness_factory: HarnessFactory) -> Harness:
    return await harness_factory(["rover:r"])
