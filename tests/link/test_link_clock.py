"""link's timers run on the injected clock (link.clock): timeouts and retransmissions follow it, not wall time."""

from __future__ import annotations

import asyncio
import heapq
import itertools
from typing import Any

import pytest

from link import CommandPolicy, CommandTimeout, MavResult, mavlink
from link.clock import FunctionClock, LinkClock, WallClock, as_link_clock, within
from link.commands import CommandChannel

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(10)]

TURNS = 10  # event-loop turns given to woken tasks


class ManualClock:
    """Time moves only in ``advance``; due sleepers wake in deadline order, each given a few loop turns."""

    def __init__(self) -> None:
        self.t = 0.0
        self._timers: list[tuple[float, int, asyncio.Future[None]]] = []
        self._order = itertools.count()

    def now(self) -> float:
        return self.t

    async def sleep(self, seconds: float) -> None:
        future = asyncio.get_running_loop().create_future()
        heapq.heappush(self._timers, (self.t + seconds, next(self._order), future))
        await future

    async def advance(self, seconds: float) -> None:
        end = self.t + seconds
        await turns()
        while self._timers and self._timers[0][0] <= end:
            due, _, future = heapq.heappop(self._timers)
            self.t = due
            if not future.done():
                future.set_result(None)
            await turns()
        self.t = end
        await turns()


async def turns() -> None:
    for _ in range(TURNS):
        await asyncio.sleep(0)


class StubConnection:
    """What a CommandChannel uses of a Connection: send (recorded), create_future, our ids."""

    source_system = 255
    source_component = 190

    def __init__(self) -> None:
        self.sent: list[Any] = []

    def send(self, message: Any, target: Any = None) -> bool:
        self.sent.append(message)
        return True

    def create_future(self) -> asyncio.Future[Any]:
        return asyncio.get_running_loop().create_future()


def arm_message(confirmation: int) -> Any:
    return mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, confirmation,
                                                1, 0, 0, 0, 0, 0, 0)


async def test_a_bare_callable_keeps_wall_time_sleeps_and_a_link_clock_is_used_as_is() -> None:
    manual = ManualClock()
    assert isinstance(manual, LinkClock) and as_link_clock(manual) is manual
    wrapped = as_link_clock(lambda: 42.0)
    assert isinstance(wrapped, FunctionClock) and wrapped.now() == 42.0
    assert isinstance(WallClock(), LinkClock)


async def test_within_times_out_on_the_injected_clock_only() -> None:
    clock = ManualClock()
    never: asyncio.Future[None] = asyncio.get_running_loop().create_future()
    task = asyncio.ensure_future(within(clock, never, 1.0))
    await clock.advance(0.999)
    assert not task.done()  # however much wall time passed
    await clock.advance(0.001)
    with pytest.raises(TimeoutError):
        await task
    assert never.cancelled()
    done: asyncio.Future[int] = asyncio.get_running_loop().create_future()
    done.set_result(7)
    assert await within(clock, done, 1.0) == 7


async def test_command_retransmissions_and_the_timeout_follow_the_injected_clock() -> None:
    clock = ManualClock()
    connection = StubConnection()
    channel = CommandChannel(connection, (1, 1), "vehicle 1/1", clock)  # type: ignore[arg-type]
    policy = CommandPolicy(timeout_s=1.0, retries=2)
    task = asyncio.ensure_future(channel.execute(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, arm_message, policy))
    await clock.advance(0.99)
    assert [m.confirmation for m in connection.sent] == [0]
    await clock.advance(0.02)
    assert [m.confirmation for m in connection.sent] == [0, 1]
    await clock.advance(1.0)
    assert [m.confirmation for m in connection.sent] == [0, 1, 2]
    await clock.advance(1.0)
    with pytest.raises(CommandTimeout) as raised:
        await task
    assert "3" in str(raised.value)  # attempts


async def test_an_ack_before_the_clock_deadline_ends_the_exchange() -> None:
    clock = ManualClock()
    connection = StubConnection()
    channel = CommandChannel(connection, (1, 1), "vehicle 1/1", clock)  # type: ignore[arg-type]
    task = asyncio.ensure_future(channel.execute(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, arm_message,
                                                 CommandPolicy(timeout_s=1.0, retries=2)))
    await clock.advance(1.5)  # one retransmission
    ack = mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED,
                                              0, 0, 255, 190)
    channel.handle_ack(ack)
    assert await task is MavResult.ACCEPTED
    assert len(connection.sent) == 2
