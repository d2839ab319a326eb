"""Setpoint streams: the latest setpoint re-sent at a fixed rate.

Autopilots drop out of offboard/guided control when setpoints stop, so a
stream keeps re-sending the latest value at ``rate_hz`` from a background
task.  A control loop may also call :meth:`SetpointStream.send_now` each
step; the background task then only fills gaps longer than one period, so
the total rate is about ``max(rate_hz, control rate)``.

PX4 only accepts a switch to OFFBOARD while setpoints already arrive
(faster than 2 Hz), so start the stream before changing mode.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Iterable
from enum import IntEnum

from .clock import FunctionClock, LinkClock, WallClock
from .connection import Connection
from .dialect import MAVLinkMessage, Quaternion, Vector3, mavlink
from .stats import Source

__all__ = ["AttitudeStream", "PositionStream", "SetpointStream", "VelocityFrame", "VelocityStream"]

_UINT32_MODULO = 1 << 32

_IGNORE_BODY_RATES = (
    mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
_IGNORE_POSITION = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
_IGNORE_VELOCITY = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
_IGNORE_ACCELERATION = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)

_MessageAt = Callable[[int], MAVLinkMessage]
"""Builds the setpoint message for a ``time_boot_ms``."""


class VelocityFrame(IntEnum):
    """Frames accepted for velocity setpoints."""

    LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED
    BODY_NED = mavlink.MAV_FRAME_BODY_NED
    """Velocity relative to the vehicle's heading (forward, right, down)."""


def _finite(name: str, values: Iterable[float]) -> tuple[float, ...]:
    checked = tuple(float(v) for v in values)
    if not all(math.isfinite(v) for v in checked):
        raise ValueError(f"{name} must be finite, got {checked}")
    return checked


def _vector(name: str, values: Iterable[float]) -> Vector3:
    x, y, z = _finite(name, values)
    return x, y, z


def _unit_quaternion(q: Quaternion) -> Quaternion:
    """``q`` scaled to unit norm; ``ValueError`` for a zero or non-finite quaternion."""
    norm = math.hypot(*q)
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion {q} cannot be normalized")
    w, x, y, z = (c / norm for c in q)
    return w, x, y, z


class SetpointStream:
    """Base of the setpoint streams; create them with ``Vehicle.stream_*``."""

    def __init__(self, connection: Connection, target: Source, rate_hz: float,
                 clock: LinkClock | Callable[[], float]) -> None:
        if not rate_hz > 0:
            raise ValueError(f"setpoint rate must be positive, got {rate_hz}")
        self.rate_hz = rate_hz
        self.sent_count = 0
        """Setpoints that left the transport."""
        self._connection = connection
        self._target = target
        # time_boot_ms comes from ``clock``; re-sends are scheduled on it if it is a LinkClock with its own
        # sleep, else on wall time
        own_timer = isinstance(clock, LinkClock) and not isinstance(clock, FunctionClock)
        self._timer: LinkClock = clock if own_timer and isinstance(clock, LinkClock) else WallClock()
        self._clock: Callable[[], float] = clock.now if isinstance(clock, LinkClock) else clock
        self._period_s = 1.0 / rate_hz
        self._message_at: _MessageAt | None = None
        self._has_setpoint = asyncio.Event()
        self._next_due = 0.0
        self._stopped = False
        self._task = connection.spawn(self._run(), name=f"{type(self).__name__} to {target[0]}/{target[1]}")

    @property
    def running(self) -> bool:
        return not self._stopped and not self._task.done()

    def send_now(self) -> None:
        """Send the latest setpoint immediately (for a control loop sending each step)."""
        self._check_running()
        if self._message_at is None:
            raise RuntimeError("no setpoint to send yet: call update() first")
        self._transmit(self._message_at)
        self._next_due = self._timer.now() + self._period_s

    def stop(self) -> None:
        """Stop re-sending (idempotent); the stream cannot be restarted."""
        self._stopped = True
        self._task.cancel()

    def _set(self, message_at: _MessageAt) -> None:
        self._check_running()
        self._message_at = message_at
        self._has_setpoint.set()

    def _check_running(self) -> None:
        if self._stopped:
            raise RuntimeError(f"{type(self).__name__} was stopped")

    def _transmit(self, message_at: _MessageAt) -> None:
        time_boot_ms = round(self._clock() * 1000) % _UINT32_MODULO
        if self._connection.send(message_at(time_boot_ms), target=self._target):
            self.sent_count += 1

    async def _run(self) -> None:
        timer = self._timer
        await self._has_setpoint.wait()
        self._next_due = max(self._next_due, timer.now())
        while True:
            delay = self._next_due - timer.now()
            if delay > 0:
                await timer.sleep(delay)
                continue
            assert self._message_at is not None
            self._transmit(self._message_at)
            self._next_due += self._period_s
            if self._next_due < timer.now():  # fell behind (event loop stall): do not burst to catch up
                self._next_due = timer.now() + self._period_s


class AttitudeStream(SetpointStream):
    """SET_ATTITUDE_TARGET stream."""

    def update(self, q_wxyz: Quaternion, thrust_normalized: float, body_rates: Vector3 | None = None) -> None:
        """Set attitude (quaternion w, x, y, z; normalized here), thrust in [-1, 1], optional body rates (rad/s)."""
        w, x, y, z = _unit_quaternion(q_wxyz)
        (thrust,) = _finite("thrust", (thrust_normalized,))
        if not -1.0 <= thrust <= 1.0:
            raise ValueError(f"normalized thrust must be within [-1, 1], got {thrust}")
        type_mask = _IGNORE_BODY_RATES if body_rates is None else 0
        roll_rate, pitch_rate, yaw_rate = _vector("body rates", body_rates or (0.0, 0.0, 0.0))
        system_id, component_id = self._target
        self._set(
            lambda time_boot_ms: mavlink.MAVLink_set_attitude_target_message(
                time_boot_ms, system_id, component_id, type_mask, [w, x, y, z], roll_rate, pitch_rate, yaw_rate, thrust
            )
        )


class _LocalNedStream(SetpointStream):
    """SET_POSITION_TARGET_LOCAL_NED stream in a fixed frame."""

    def __init__(
        self, connection: Connection, target: Source, rate_hz: float, clock: LinkClock | Callable[[], float], frame: int
    ) -> None:
        super().__init__(connection, target, rate_hz, clock)
        self.frame = frame

    def _set_target(
        self, type_mask: int, position: Vector3, velocity: Vector3, yaw: float | None, yaw_rate: float | None
    ) -> None:
        if yaw is None:
            type_mask |= mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
        if yaw_rate is None:
            type_mask |= mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        yaw_value, yaw_rate_value = _finite("yaw / yaw rate", (yaw or 0.0, yaw_rate or 0.0))
        system_id, component_id = self._target
        frame = self.frame
        self._set(
            lambda time_boot_ms: mavlink.MAVLink_set_position_target_local_ned_message(
                time_boot_ms,
                system_id,
                component_id,
                frame,
                type_mask,
                *position,
                *velocity,
                0.0,
                0.0,
                0.0,
                yaw_value,
                yaw_rate_value,
            )
        )


class VelocityStream(_LocalNedStream):
    """Velocity setpoints (m/s) in LOCAL_NED or BODY_NED, with optional yaw (rad) or yaw rate (rad/s)."""

    def update(self, velocity: Vector3, *, yaw: float | None = None, yaw_rate: float | None = None) -> None:
        """Set the velocity and, optionally, the yaw or yaw rate to hold (both ignored when ``None``)."""
        self._set_target(
            _IGNORE_POSITION | _IGNORE_ACCELERATION, (0.0, 0.0, 0.0), _vector("velocity", velocity), yaw, yaw_rate
        )


class PositionStream(_LocalNedStream):
    """Position setpoints (m, LOCAL_NED) with optional yaw (rad) or yaw rate (rad/s)."""

    def update(self, position: Vector3, *, yaw: float | None = None, yaw_rate: float | None = None) -> None:
        """Set the position and, optionally, the yaw or yaw rate to hold (both ignored when ``None``)."""
        self._set_target(
            _IGNORE_VELOCITY | _IGNORE_ACCELERATION, _vector("position", position), (0.0, 0.0, 0.0), yaw, yaw_rate
        )
