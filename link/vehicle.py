"""Handle for one vehicle ``(system_id, component_id)`` on a connection.

Keeps the latest telemetry, lets callers await state changes, runs commands
with the MAVLink command protocol, streams setpoints, watches the link and
estimates the link delay.  All waiting is event-driven: predicates are
re-evaluated whenever a message from the vehicle arrives or the link state
changes.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from . import modes
from .commands import CommandChannel, CommandPolicy, MessageBuilder, ProgressHandler
from .connection import Connection
from .dialect import LandedState, MAVLinkMessage, MavResult, mavlink, message_id
from .errors import CommandFailed, LinkError, LinkTimeout
from .setpoints import AttitudeStream, PositionStream, SetpointStream, VelocityFrame, VelocityStream
from .stats import ComponentStats, Source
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
    is_finite,
)
from .timesync import ClockSync

__all__ = ["Vehicle", "VehicleStats", "wait_vehicle"]

_log = logging.getLogger(__name__)

_S = TypeVar("_S", bound=Sample)
_Stream = TypeVar("_Stream", bound=SetpointStream)
Predicate = Callable[["Vehicle"], bool]

_DEFAULT_COMMAND_POLICY = CommandPolicy()
_FORCE_DISARM_MAGIC = 21196.0
_RATE_WINDOW_S = 2.0


@dataclass(frozen=True, slots=True)
class VehicleStats:
    """Snapshot of a vehicle's link statistics."""

    rx_messages: int
    rx_rate_hz: float
    last_seen_age_s: float | None
    lost_messages: int
    loss_ratio: float
    rejected_non_finite: int
    link_losses: int


class _RateWindow:
    """Message rate over a sliding time window."""

    def __init__(self, window_s: float) -> None:
        self._window_s = window_s
        self._times: deque[float] = deque()
        self._first: float | None = None

    def add(self, t: float) -> None:
        if self._first is None:
            self._first = t
        self._times.append(t)
        self._forget_before(t - self._window_s)

    def rate(self, now: float) -> float:
        if self._first is None:
            return 0.0
        self._forget_before(now - self._window_s)
        span = min(self._window_s, now - self._first)
        return len(self._times) / span if span > 0 else 0.0

    def _forget_before(self, t: float) -> None:
        while self._times and self._times[0] < t:
            self._times.popleft()


class Vehicle:
    """One remote vehicle on a :class:`~link.connection.Connection`.

    ``clock`` (seconds, default ``time.monotonic``) stamps received samples,
    drives link-loss detection and fills ``time_boot_ms`` of setpoints.  The
    link is considered lost after ``link_timeout_s`` without any message.
    """

    def __init__(
        self,
        connection: Connection,
        system_id: int = 1,
        component_id: int = mavlink.MAV_COMP_ID_AUTOPILOT1,
        *,
        clock: Callable[[], float] = time.monotonic,
        link_timeout_s: float = 1.5,
        command_policy: CommandPolicy = _DEFAULT_COMMAND_POLICY,
    ) -> None:
        self.connection = connection
        self.system_id = system_id
        self.component_id = component_id
        self.name = f"vehicle {system_id}/{component_id}"
        self.link_timeout_s = link_timeout_s
        self.command_policy = command_policy
        self._clock = clock
        self._latest: dict[type[Sample], Sample] = {}
        self._waiters: list[tuple[Predicate, asyncio.Future[None]]] = []
        self._commands = CommandChannel(connection, self.source, self.name)
        self._clock_sync = ClockSync()
        self._rx_messages = 0
        self._rejected_non_finite = 0
        self._link_losses = 0
        self._last_rx: float | None = None
        self._rx_rate = _RateWindow(_RATE_WINDOW_S)
        self._streams: list[SetpointStream] = []
        self._timesync_task: asyncio.Task[None] | None = None
        self._subscription = connection.subscribe(self._handle_message, system_id=system_id, component_id=component_id)
        self._watchdog = connection.spawn(self._watch_link(), name=f"{self.name} link watchdog")

    @property
    def source(self) -> Source:
        """``(system_id, component_id)``."""
        return self.system_id, self.component_id

    def close(self) -> None:
        """Stop listening, streaming and watching, fail pending waits (the connection stays open)."""
        for _, future in self._waiters:
            if not future.done():
                future.set_exception(LinkError(f"{self.name} was closed"))
        self._subscription.unsubscribe()
        self._watchdog.cancel()
        if self._timesync_task is not None:
            self._timesync_task.cancel()
        for stream in self._streams:
            stream.stop()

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
            rejected_non_finite=self._rejected_non_finite,
            link_losses=self._link_losses,
        )

    async def _watch_link(self) -> None:
        poll_s = self.link_timeout_s / 10
        link_was_ok = self.link_ok
        while True:
            await asyncio.sleep(poll_s)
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
            await asyncio.sleep(period_s)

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

    def _handle_timesync(self, message: MAVLinkMessage) -> None:
        if message.tc1 == 0:  # the vehicle asks for our time
            self.connection.send(mavlink.MAVLink_timesync_message(self._now_ns(), message.ts1), target=self.source)
        else:
            self._clock_sync.on_response(message.tc1, message.ts1, self._now_ns())

    # ------------------------------------------------------------ receive

    def _handle_message(self, message: MAVLinkMessage) -> None:
        now = self._clock()
        self._rx_messages += 1
        self._last_rx = now
        self._rx_rate.add(now)
        message_type = message.get_type()
        if message_type == "COMMAND_ACK":
            self._commands.handle_ack(message)
        elif message_type == "TIMESYNC":
            self._handle_timesync(message)
        else:
            decoder = TELEMETRY_DECODERS.get(message_type)
            if decoder is not None:
                self._store(decoder(message, now))
        self._notify()

    def _store(self, sample: Sample | None) -> None:
        if sample is None:
            return
        if not is_finite(sample):
            self._rejected_non_finite += 1
            return
        self._latest[type(sample)] = sample
        if sample.time_boot_ms is not None:
            self._clock_sync.on_timestamp(sample.time_boot_ms / 1000, sample.received_at)

    def _notify(self) -> None:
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

    async def wait_for(self, predicate: Predicate, timeout: float | None, description: str = "condition") -> None:
        """Return once ``predicate(vehicle)`` holds; raise :class:`LinkTimeout` after ``timeout`` seconds."""
        if predicate(self):
            return
        waiter = (predicate, self.connection.create_future())
        self._waiters.append(waiter)
        try:
            async with asyncio.timeout(timeout):
                await waiter[1]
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

    # ------------------------------------------------------------ commands

    async def command_long(
        self,
        command: int,
        *params: float,
        timeout: float | None = None,
        retries: int | None = None,
        check: bool = False,
        on_progress: ProgressHandler | None = None,
    ) -> MavResult:
        """Send COMMAND_LONG with up to 7 params (missing ones are 0) and return the ACK result.

        ``timeout``/``retries`` override :attr:`command_policy`.  Raises
        :class:`CommandTimeout` without a final ACK and, with ``check``,
        :class:`CommandFailed` for any result but ACCEPTED.
        """
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG takes at most 7 params, got {len(params)}")
        padded = [float(p) for p in params] + [0.0] * (7 - len(params))

        def build(confirmation: int) -> MAVLinkMessage:
            return mavlink.MAVLink_command_long_message(
                self.system_id, self.component_id, command, confirmation, *padded
            )

        return await self._execute(command, build, self._policy(timeout, retries), check, on_progress)

    async def command_int(
        self,
        command: int,
        param1: float = 0.0,
        param2: float = 0.0,
        param3: float = 0.0,
        param4: float = 0.0,
        x: int = 0,
        y: int = 0,
        z: float = 0.0,
        *,
        frame: int = mavlink.MAV_FRAME_GLOBAL,
        timeout: float | None = None,
        retries: int | None = None,
        check: bool = False,
        on_progress: ProgressHandler | None = None,
    ) -> MavResult:
        """Send COMMAND_INT (``x``/``y``: latitude/longitude in degE7 for global frames); see :meth:`command_long`."""
        message = mavlink.MAVLink_command_int_message(
            self.system_id, self.component_id, frame, command, 0, 0, param1, param2, param3, param4, x, y, z
        )
        policy = self._policy(timeout, retries)
        return await self._execute(command, lambda _confirmation: message, policy, check, on_progress)

    def _policy(self, timeout: float | None, retries: int | None) -> CommandPolicy:
        """:attr:`command_policy` with per-call overrides."""
        policy = self.command_policy
        if timeout is not None:
            policy = dataclasses.replace(policy, timeout_s=timeout)
        if retries is not None:
            policy = dataclasses.replace(policy, retries=retries)
        return policy

    async def _execute(
        self,
        command: int,
        build: MessageBuilder,
        policy: CommandPolicy,
        check: bool,
        on_progress: ProgressHandler | None,
    ) -> MavResult:
        result = await self._commands.execute(command, build, policy, on_progress)
        if check and result is not MavResult.ACCEPTED:
            raise CommandFailed(self.name, command, result)
        return result

    async def arm(self, *, check: bool = True) -> MavResult:
        return await self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, check=check)

    async def disarm(self, force: bool = False, *, check: bool = True) -> MavResult:
        """Disarm; ``force`` disarms even in flight (the autopilot's safety checks are bypassed)."""
        return await self.command_long(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, _FORCE_DISARM_MAGIC if force else 0.0, check=check
        )

    async def set_message_interval(self, message: int | str, rate_hz: float, *, check: bool = True) -> MavResult:
        """Ask for ``message`` (id or name) at ``rate_hz``; 0 stops it."""
        if rate_hz < 0:
            raise ValueError(f"message rate must not be negative, got {rate_hz}")
        interval_us = 1e6 / rate_hz if rate_hz > 0 else -1.0
        return await self.command_long(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id(message), interval_us, check=check
        )

    async def request_message(self, message: int | str, *, check: bool = True) -> MavResult:
        """Ask the vehicle to send ``message`` (id or name) once."""
        return await self.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, message_id(message), check=check)

    async def takeoff(self, altitude_m: float, *, check: bool = True) -> MavResult:
        """MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above home.

        PX4 expects an AMSL altitude: it is computed from HOME_POSITION (or the
        global position); when neither is known PX4's default takeoff
        altitude is used.  ArduPilot takes the relative altitude and must be
        in GUIDED and armed.
        """
        heartbeat = self._require_heartbeat("take off")
        if heartbeat.autopilot != mavlink.MAV_AUTOPILOT_PX4:
            return await self.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude_m, check=check)
        home_altitude = self._home_altitude_msl()
        if home_altitude is None:
            _log.warning("%s: home altitude unknown; PX4 will use its default takeoff altitude", self.name)
        target_altitude = math.nan if home_altitude is None else home_altitude + altitude_m
        return await self.command_long(
            mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, target_altitude, check=check
        )

    def _home_altitude_msl(self) -> float | None:
        if self.home is not None:
            return self.home.altitude_msl_m
        position = self.global_position
        return None if position is None else position.altitude_msl_m - position.relative_altitude_m

    async def land(self, *, check: bool = True) -> MavResult:
        """Switch to the land mode (:func:`link.modes.land_mode_for`; ground vehicles hold)."""
        return await self.set_mode(self.land_mode(), check=check)

    async def hold(self, *, check: bool = True) -> MavResult:
        """Switch to the hold mode (:func:`link.modes.hold_mode_for`)."""
        return await self.set_mode(self.hold_mode(), check=check)

    async def return_to_launch(self, *, check: bool = True) -> MavResult:
        return await self.command_long(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, check=check)

    async def set_mode(self, name: str, *, check: bool = True) -> MavResult:
        """MAV_CMD_DO_SET_MODE to mode ``name``, encoded for the autopilot the HEARTBEAT reports."""
        heartbeat = self._require_heartbeat("set a mode")
        params = modes.do_set_mode_params(heartbeat.autopilot, heartbeat.vehicle_type, name)
        return await self.command_long(mavlink.MAV_CMD_DO_SET_MODE, *params, check=check)

    def offboard_mode(self, attitude_control: bool) -> str:
        """:func:`link.modes.offboard_mode_for` this vehicle."""
        heartbeat = self._require_heartbeat("choose the offboard mode")
        return modes.offboard_mode_for(heartbeat.autopilot, heartbeat.vehicle_type, attitude_control)

    def hold_mode(self) -> str:
        """:func:`link.modes.hold_mode_for` this vehicle."""
        heartbeat = self._require_heartbeat("choose the hold mode")
        return modes.hold_mode_for(heartbeat.autopilot, heartbeat.vehicle_type)

    def land_mode(self) -> str:
        """:func:`link.modes.land_mode_for` this vehicle."""
        heartbeat = self._require_heartbeat("choose the land mode")
        return modes.land_mode_for(heartbeat.autopilot, heartbeat.vehicle_type)

    def _require_heartbeat(self, action: str) -> Heartbeat:
        heartbeat = self.heartbeat
        if heartbeat is None:
            raise LinkError(f"{self.name}: no HEARTBEAT received yet, cannot {action}")
        return heartbeat

    # ------------------------------------------------------------ setpoints

    def stream_attitude(self, rate_hz: float) -> AttitudeStream:
        """SET_ATTITUDE_TARGET stream (see :class:`~link.setpoints.AttitudeStream`)."""
        return self._add_stream(AttitudeStream(self.connection, self.source, rate_hz, self._clock))

    def stream_velocity(self, rate_hz: float, frame: VelocityFrame = VelocityFrame.LOCAL_NED) -> VelocityStream:
        """SET_POSITION_TARGET_LOCAL_NED velocity stream in ``frame``."""
        return self._add_stream(VelocityStream(self.connection, self.source, rate_hz, self._clock, frame))

    def stream_position(self, rate_hz: float) -> PositionStream:
        """SET_POSITION_TARGET_LOCAL_NED position stream (LOCAL_NED)."""
        return self._add_stream(
            PositionStream(self.connection, self.source, rate_hz, self._clock, mavlink.MAV_FRAME_LOCAL_NED)
        )

    def _add_stream(self, stream: _Stream) -> _Stream:
        self._streams = [s for s in self._streams if s.running]
        self._streams.append(stream)
        return stream


async def wait_vehicle(
    connection: Connection, *, timeout: float, system_id: int | None = None, **vehicle_options: Any
) -> Vehicle:
    """Wait for an autopilot HEARTBEAT (from ``system_id`` or anyone) and return a :class:`Vehicle` for its sender.

    ``vehicle_options`` go to the :class:`Vehicle` constructor.
    """
    heartbeat = await connection.wait_message(
        "HEARTBEAT",
        system_id=system_id,
        predicate=lambda message: message.autopilot != mavlink.MAV_AUTOPILOT_INVALID,
        timeout=timeout,
    )
    vehicle = Vehicle(connection, heartbeat.get_srcSystem(), heartbeat.get_srcComponent(), **vehicle_options)
    vehicle._handle_message(heartbeat)  # seed with the heartbeat that revealed it
    return vehicle
