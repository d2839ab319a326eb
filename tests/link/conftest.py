"""Fixtures for the link tests: a listening connection and fake autopilots talking to it over loopback UDP."""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Any

import pytest_asyncio
from link_fake_autopilot import LOOPBACK, FakeAutopilot
from link_test_helpers import SpawnFake, leaked_tasks

from link import Connection, Vehicle, open_connection


@pytest_asyncio.fixture
async def connection() -> AsyncIterator[Connection]:
    """``udpin://127.0.0.1:0``; after the test (and its fakes) it is closed and no task may survive."""
    conn = await open_connection(f"udpin://{LOOPBACK}:0")
    yield conn
    await conn.close()
    assert leaked_tasks() == []


@pytest_asyncio.fixture
async def spawn_fake(connection: Connection) -> AsyncIterator[SpawnFake]:
    """Factory of fake autopilots sending to ``connection``; closed after the test."""
    fakes: list[FakeAutopilot] = []

    async def spawn(**options: Any) -> FakeAutopilot:
        fake = FakeAutopilot(**options)
        fakes.append(fake)
        await fake.start_udp(remote=connection.local_address)
        return fake

    yield spawn
    for fake in fakes:
        await fake.close()


@pytest_asyncio.fixture
async def fake(spawn_fake: SpawnFake) -> FakeAutopilot:
    """A PX4 quadrotor, system 1 component 1."""
    return await spawn_fake()


@pytest_asyncio.fixture
async def vehicle(connection: Connection, fake: FakeAutopilot) -> Vehicle:
    """Vehicle handle for ``fake``, after its first HEARTBEAT."""
    handle = Vehicle(connection, fake.system_id, fake.component_id)
    await handle.wait_heartbeat(timeout=5)
    return handle
