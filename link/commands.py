"""The MAVLink command protocol (COMMAND_LONG / COMMAND_INT with COMMAND_ACK).

A command is sent and its COMMAND_ACK awaited; without an answer within the
timeout it is retransmitted (COMMAND_LONG with ``confirmation`` incremented)
up to ``retries`` times.  MAV_RESULT_IN_PROGRESS means the vehicle is working
on it: no retransmission, the wait for the final ACK is extended by
``in_progress_timeout`` after each progress report.  Timeouts run on the
channel's :class:`~link.clock.LinkClock` (wall time by default).
"""

from __future__ import annotations

import asyncio
import collections
from collections.abc import Callable
from dataclasses import dataclass

from .clock import LinkClock, WallClock, within
from .connection import Connection
from .dialect import MAVLinkMessage, MavResult
from .errors import CommandTimeout
from .stats import Source

__all__ = ["CommandChannel", "CommandPolicy", "MessageBuilder", "ProgressHandler"]

_PROGRESS_UNKNOWN = 255

MessageBuilder = Callable[[int], MAVLinkMessage]
"""Builds the command message for a given ``confirmation`` (attempt number, from 0)."""

ProgressHandler = Callable[[int | None], None]
"""Receives the progress percentage of an IN_PROGRESS ACK (``None`` if the vehicle gives none)."""


@dataclass(frozen=True, slots=True)
class CommandPolicy:
    """Timing of one command exchange."""

    timeout_s: float = 1.0
    """Wait for an ACK before retransmitting."""
    retries: int = 3
    """Retransmissions after the first attempt."""
    in_progress_timeout_s: float = 10.0
    """Wait for the next ACK after MAV_RESULT_IN_PROGRESS."""


class _AckMailbox:
    """COMMAND_ACKs of one in-flight command, buffered so none is lost between awaits."""

    def __init__(self, connection: Connection) -> None:
        self._connection = connection
        self._acks: collections.deque[MAVLinkMessage] = collections.deque()
        self._waiter: asyncio.Future[None] | None = None

    def put(self, ack: MAVLinkMessage) -> None:
        self._acks.append(ack)
        if self._waiter is not None and not self._waiter.done():
            self._waiter.set_result(None)

    async def get(self) -> MAVLinkMessage:
        while not self._acks:
            self._waiter = self._connection.create_future()
            await self._waiter
        return self._acks.popleft()


class CommandChannel:
    """Runs commands to one vehicle, matching each COMMAND_ACK to its command id.

    Only one command per command id is in flight at a time (later callers
    queue), since ACKs only identify the command id.
    """

    def __init__(self, connection: Connection, target: Source, subject: str, clock: LinkClock | None = None) -> None:
        self._connection = connection
        self._clock = clock or WallClock()
        self._target = target
        self._subject = subject
        self._mailboxes: dict[int, _AckMailbox] = {}
        self._locks: collections.defaultdict[int, asyncio.Lock] = collections.defaultdict(asyncio.Lock)

    def handle_ack(self, ack: MAVLinkMessage) -> None:
        """Route a COMMAND_ACK from the vehicle to the waiting command, if it is addressed to us."""
        mailbox = self._mailboxes.get(ack.command)
        if mailbox is not None and self._addressed_to_us(ack):
            mailbox.put(ack)

    def _addressed_to_us(self, ack: MAVLinkMessage) -> bool:
        """Target fields of 0 (MAVLink 1 senders, broadcasts) match anyone."""
        system_ok = ack.target_system in (0, self._connection.source_system)
        return system_ok and ack.target_component in (0, self._connection.source_component)

    async def execute(
        self, command: int, build: MessageBuilder, policy: CommandPolicy, on_progress: ProgressHandler | None = None
    ) -> MavResult:
        """Send ``command`` built by ``build`` until a final ACK arrives; return its result.

        Raises :class:`CommandTimeout` when the vehicle never gives a final answer.
        """
        async with self._locks[command]:
            mailbox = self._mailboxes[command] = _AckMailbox(self._connection)
            try:
                return await self._exchange(command, build, policy, mailbox, on_progress)
            finally:
                del self._mailboxes[command]

    async def _exchange(
        self,
        command: int,
        build: MessageBuilder,
        policy: CommandPolicy,
        mailbox: _AckMailbox,
        on_progress: ProgressHandler | None,
    ) -> MavResult:
        clock = self._clock
        started = clock.now()
        attempt = 0
        in_progress = False
        self._connection.send(build(attempt), target=self._target)
        while True:
            try:
                timeout = policy.in_progress_timeout_s if in_progress else policy.timeout_s
                ack = await within(clock, mailbox.get(), timeout)
            except TimeoutError:
                if in_progress or attempt >= policy.retries:
                    raise CommandTimeout(self._subject, command, attempt + 1, clock.now() - started) from None
                attempt += 1
                self._connection.send(build(attempt), target=self._target)
                continue
            result = MavResult.from_wire(ack.result)
            if result is not MavResult.IN_PROGRESS:
                return result
            in_progress = True
            if on_progress is not None:
                on_progress(None if ack.progress == _PROGRESS_UNKNOWN else ack.progress)
