"""What a vehicle handle hears: telemetry, link health, clock sync, and waiting on them.

:class:`VehicleState` is the receiving half of :class:`link.vehicle.Vehicle`:
it subscribes to one ``(system_id, component_id)`` on a connection, keeps the
latest accepted sample of each telemetry type, routes COMMAND_ACKs to the
command channel, answers and sends TIMESYNC, watches for link loss and lets
callers await predicates, re-evaluated whenever a message from the vehicle
arrives or the link state changes.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from typing import Self, TypeVar

from .clock import LinkClock, as_link_clock, within
from .commands import CommandChannel, CommandPolicy
from .connection import Connection
from .dialect import LandedState, MAVLinkMessage, mavlink
from .errors import LinkError, LinkTimeout
from .gates import REJECTION_REASONS, TelemetryGate, TelemetryLimits
from .heartbeats import HeartbeatFilter, mavlink_version
from .stats import ComponentStats, RateWindow, Source, VehicleStats
from .telemetry import (
    TELEMETRY_DECODERS,
    Attitude,
    Battery,
    ExtendedState,
    GlobalPosition,
    Gps,
    Heartbeat,
    Home,
    PositionNed,
    Sample,
    SysStatus,
)
from .timesync import ClockSync
from .transport import Peer

__all__ = ["VehicleState"]

_log = logging.getLogger("link.vehicle")  # the vehicle handle's logger, whichever module of it logs

_S = TypeVar("_S", bound=Sample)

_DEFAULT_COMMAND_POLICY = CommandPolicy()
_RATE_WINDOW_S = 2.0
_REASONS = ("impostor", "identity", "unconfirmed", *REJECTION_REASONS)
MessageListener = Callable[[MAVLinkMessage], None]


class VehicleState:
    """Receiving side of a vehicle handle; see :class:`link.vehicle.Vehicle` for the parameters."""

    def __init__(
        self,
        connection: Connection,
        system_id: int = 1,
        component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        *,
        clock: LinkClock | Callable[[], float] = time.monotonic,
        link_timeout_s: float = 1.5,
        command_policy: CommandPolicy = _DEFAULT_COMMAND_POLICY,
        peer: Peer | None = None,
        limits: TelemetryLimits | None = None,
        heartbeat_confirmations: int = 2,
    ) -> None:
        self.connection = connection
        self.system_id = system_id
        self.component_id = component_id
        self.name = f"vehicle {system_id}/{component_id}"
        self.link_timeout_s = link_timeout_s
        self.command_policy = command_policy
        self._link_clock = as_link_clock(clock)  # every timer of the handle runs on it (link.clock)
        self._clock = self._link_clock.now
        self._latest: dict[type[Sample], Sample] = {}
        self._waiters: list[tuple[Callable[[Self], bool], asyncio.Future[None]]] = []
        self._commands = CommandChannel(connection, self.source, self.name, self._link_clock)
        self._clock_sync = ClockSync()
        self.peer = peer
        """The sender address the vehicle is bound to (``None``: any; streams have none)."""
        if peer is not None:
            connection.pin_peer(system_id, peer)
        self._gate = TelemetryGate(limits)
        self._heartbeats = HeartbeatFilter(heartbeat_confirmations)
        self._listeners: list[MessageListener] = []
        self._rx_messages = 0
        self._rejected = dict.fromkeys(_REASONS, 0)
        self._last_rejected_at: dict[type[Sample], float] = {}
        self._last_accepted_at: dict[type[Sample], float] = {}
        self._link_losses = 0
        self._last_rx: float | None = None
        self._rx_rate = RateWindow(_RATE_WINDOW_S)
        self._timesync_task: asyncio.Task[None] | None = None
        self._subscription = connection.subscribe(self._handle_message, system_id=system_id, component_id=component_id)
        self._watchdog = connection.spawn(self._watch_link(), name=f"{self.name} link watchdog")

    @property
    def source(self) -> Source:
        """``(system_id, component_id)``."""
        return self.system_id, self.component_id

    def close(self) -> None:
        """Stop listening and watching, fail pending waits (the connection stays open)."""
        for _, future in self._waiters:
            if not future.done():
                future.set_exception(LinkError(f"{self.name} was closed"))
        self._subscription.unsubscribe()
        self._listeners.clear()
        self._watchdog.cancel()
        if self._timesync_task is not None:
            self._timesync_task.cancel()

    # ------------------------------------------------------------ telemetry

    def latest(self, sample_type: type[_S]) -> _S | None:
        """Most recent accepted sample of ``sample_type``."""
        sample = self._latest.get(sample_type)
        return sample if isinstance(sample, sample_type) else None

    @property
    def heartbeat(self) -> Heartbeat | None:
        return self.latest(Heartbeat)

    @property
    def position_ned(self) -> PositionNed | None:
        return self.latest(PositionNed)

    @property
    def attitude(self) -> Attitude | None:
        return self.latest(Attitude)

    @property
    def global_position(self) -> GlobalPosition | None:
        return self.latest(GlobalPosition)

    @property
    def battery(self) -> Battery | None:
        """Latest BATTERY_STATUS (of whichever battery reported last)."""
        return self.latest(Battery)

    @property
    def gps(self) -> Gps | None:
        return self.latest(Gps)

    @property
    def sys_status(self) -> SysStatus | None:
        return self.latest(SysStatus)

    @property
    def home(self) -> Home | None:
        return self.latest(Home)

    @property
    def extended_state(self) -> ExtendedState | None:
        return self.latest(ExtendedState)

    @property
    def armed(self) -> bool | None:
        heartbeat = self.heartbeat
        return heartbeat.armed if heartbeat is not None else None

    @property
    def mode(self) -> str | None:
        heartbeat = self.heartbeat
        return heartbeat.mode if heartbeat is not None else None

    @property
    def landed_state(self) -> LandedState | None:
        state = self.extended_state
        return state.landed_state if state is not None else None

    # ------------------------------------------------------------ link

    @property
    def link_ok(self) -> bool:
        """Whether a message arrived within the last ``link_timeout_s``."""
        return self._last_rx is not None and self._clock() - self._last_rx < self.link_timeout_s

    @property
    def stats(self) -> VehicleStats:
        now = self._clock()
        component = self.connection.stats.components.get(self.source, ComponentStats())
        return VehicleStats(
            rx_messages=self._rx_messages,
            rx_rate_hz=self._rx_rate.rate(now),
            last_seen_age_s=None if self._last_rx is None else now - self._last_rx,
            lost_messages=component.lost_messages,
            loss_ratio=component.loss_ratio,
            rejected_non_finite=self._rejected["non_finite"],
            link_losses=self._link_losses,
            rejected=dict(self._rejected),
        )

    @property
    def limits(self) -> TelemetryLimits:
        """The telemetry gates' envelope (see :mod:`link.gates`)."""
        return self._gate.limits

    def rejecting_for(self, sample_type: type[Sample], now: float) -> float:
        """How long ``sample_type`` has been rejected with none accepted since (0: its latest one was accepted)."""
        rejected = self._last_rejected_at.get(sample_type)
        accepted = self._last_accepted_at.get(sample_type)
        if rejected is None or (accepted is not None and accepted >= rejected):
            return 0.0
        return now - (accepted if accepted is not None else rejected)

    def listen(self, listener: MessageListener) -> Callable[[], None]:
        """Call ``listener(message)`` for each message of the vehicle that passed the binding and the gates
        (telemetry accepted, TIMESYNC replies to our own requests, everything else as it came); returns
        the function that stops it."""
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener) if listener in self._listeners else None

    async def _watch_link(self) -> None:
        poll_s = self.link_timeout_s / 10
        link_was_ok = self.link_ok
        while True:
            await self._link_clock.sleep(poll_s)
            link_ok = self.link_ok
            if link_ok != link_was_ok:
                link_was_ok = link_ok
                if not link_ok:
                    self._link_losses += 1
                    _log.warning("%s: link lost (nothing received for %.1f s)", self.name, self.link_timeout_s)
                self._notify()

    # ------------------------------------------------------------ time sync

    def start_timesync(self, rate_hz: float = 1.0) -> None:
        """Send TIMESYNC requests at ``rate_hz`` (idempotent); see :mod:`link.timesync` for the method."""
        if rate_hz <= 0:
            raise ValueError(f"timesync rate must be positive, got {rate_hz}")
        if self._timesync_task is None:
            self._timesync_task = self.connection.spawn(
                self._send_timesync(1.0 / rate_hz), name=f"{self.name} timesync"
            )

    async def _send_timesync(self, period_s: float) -> None:
        while True:
            ts1 = self._now_ns()
            self._clock_sync.request_sent(ts1)
            self.connection.send(mavlink.MAVLink_timesync_message(0, ts1), target=self.source)
            await self._link_clock.sleep(period_s)

    @property
    def clock_offset_s(self) -> float | None:
        """Vehicle boot clock minus local clock (from TIMESYNC), seconds."""
        return self._clock_sync.offset_s

    @property
    def link_delay_estimate_s(self) -> float | None:
        """Smoothed one-way delay of telemetry from the vehicle, seconds (``None`` before TIMESYNC replies)."""
        return self._clock_sync.link_delay_s

    @property
    def round_trip_s(self) -> float | None:
        """Latest TIMESYNC round-trip time, seconds."""
        return self._clock_sync.round_trip_s

    def to_local_time(self, time_boot_ms: int) -> float | None:
        """A vehicle ``time_boot_ms`` on the local clock, once TIMESYNC gave the offset."""
        return self._clock_sync.to_local_time(time_boot_ms / 1000)

    def _now_ns(self) -> int:
        return round(self._clock() * 1e9)

    def _handle_timesync(self, message: MAVLinkMessage) -> bool:
        """Answer a request, or account for a reply; whether it is a reply to one of our requests."""
        if message.tc1 == 0:  # the vehicle asks for our time
            self.connection.send(mavlink.MAVLink_timesync_message(self._now_ns(), message.ts1), target=self.source)
            return False
        return self._clock_sync.on_response(message.tc1, message.ts1, self._now_ns())

    # ------------------------------------------------------------ receive

    def _handle_message(self, message: MAVLinkMessage) -> None:
        if self.peer is not None and self.connection.current_peer not in (None, self.peer):
            self._rejected["impostor"] += 1  # our ids from another sender: never this vehicle
            return
        self._receive(message)

    def _receive(self, message: MAVLinkMessage) -> None:
        """A message known to come from the bound sender."""
        now = self._clock()
        self._rx_messages += 1
        self._last_rx = now
        self._rx_rate.add(now)
        if self._accepted(message, now):
            for listener in tuple(self._listeners):
                listener(message)
        self._notify()

    def _accepted(self, message: MAVLinkMessage, now: float) -> bool:
        message_type = message.get_type()
        if message_type == "COMMAND_ACK":
            self._commands.handle_ack(message)
            return True
        if message_type == "TIMESYNC":
            return self._handle_timesync(message)
        decoder = TELEMETRY_DECODERS.get(message_type)
        if decoder is None:
            stamp = getattr(message, "time_boot_ms", None)
            return not isinstance(stamp, int) or self._gated(Sample(received_at=now, time_boot_ms=stamp), message_type)
        sample = decoder(message, now)
        if sample is None:
            return False
        if isinstance(sample, Heartbeat):
            return self._offer_heartbeat(sample, mavlink_version(message))
        if not self._gated(sample, message_type):
            return False
        self._latest[type(sample)] = sample
        self._last_accepted_at[type(sample)] = now
        if sample.time_boot_ms is not None:
            self._clock_sync.on_timestamp(sample.time_boot_ms / 1000, sample.received_at)
        return True

    def _gated(self, sample: Sample, kind: str) -> bool:
        reason = self._gate.check(sample, kind)
        if reason is not None:
            self._reject(reason, sample)
        return reason is None

    def _offer_heartbeat(self, heartbeat: Heartbeat, version: int) -> bool:
        reason = self._heartbeats.offer(heartbeat, version)
        if reason is not None:
            self._rejected[reason] += 1
            if reason == "identity":
                _log.warning("%s: ignored a HEARTBEAT of another identity (autopilot %d, type %d, MAVLink %d)",
                             self.name, heartbeat.autopilot, heartbeat.vehicle_type, version)
                return False
        confirmed = self._heartbeats.confirmed
        if confirmed is not None:
            self._latest[Heartbeat] = confirmed
        return confirmed is heartbeat

    def _reject(self, reason: str, sample: Sample) -> None:
        self._rejected[reason] += 1
        self._last_rejected_at[type(sample)] = sample.received_at

    def _notify(self: Self) -> None:
        for predicate, future in tuple(self._waiters):
            if future.done():
                continue
            try:
                satisfied = predicate(self)
            except Exception as error:
                future.set_exception(error)
                continue
            if satisfied:
                future.set_result(None)

    # ------------------------------------------------------------ waiting

    async def wait_for(
        self, predicate: Callable[[Self], bool], timeout: float | None, description: str = "condition"
    ) -> None:
        """Return once ``predicate(vehicle)`` holds; raise :class:`LinkTimeout` after ``timeout`` seconds."""
        if predicate(self):
            return
        waiter = (predicate, self.connection.create_future())
        self._waiters.append(waiter)
        try:
            await within(self._link_clock, waiter[1], timeout)
        except TimeoutError:
            assert timeout is not None
            raise LinkTimeout(self.name, description, timeout) from None
        finally:
            self._waiters.remove(waiter)

    async def wait_heartbeat(self, timeout: float | None = None) -> Heartbeat:
        """The next HEARTBEAT from the vehicle."""
        previous = self.heartbeat
        await self.wait_for(lambda v: v.heartbeat is not previous, timeout, "HEARTBEAT")
        heartbeat = self.heartbeat
        assert heartbeat is not None
        return heartbeat

    async def wait_armed(self, armed: bool = True, timeout: float | None = None) -> None:
        """Until the HEARTBEAT armed flag equals ``armed``."""
        await self.wait_for(lambda v: v.armed is armed, timeout, "armed" if armed else "disarmed")

    async def wait_mode(self, name: str, timeout: float | None = None) -> None:
        """Until the HEARTBEAT reports mode ``name``."""
        wanted = name.upper()
        await self.wait_for(lambda v: v.mode == wanted, timeout, f"mode {wanted}")

    async def wait_landed_state(self, state: LandedState | int | str, timeout: float | None = None) -> None:
        """Until EXTENDED_SYS_STATE reports ``state`` (enum, number or name such as ``"IN_AIR"``)."""
        wanted = LandedState[state.upper()] if isinstance(state, str) else LandedState(state)
        await self.wait_for(lambda v: v.landed_state is wanted, timeout, f"landed state {wanted.name}")

    async def wait_link_lost(self, timeout: float | None = None) -> None:
        """Until no message arrived for ``link_timeout_s`` (returns at once if the link is not up)."""
        await self.wait_for(lambda v: not v.link_ok, timeout, "link loss")
