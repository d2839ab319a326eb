"""What a vehicle handle tells the vehicle: commands, arming, message rates, takeoff, flight modes.

:class:`VehicleCommands` adds to :class:`~link.vehicle_state.VehicleState` the
MAVLink command protocol (COMMAND_LONG / COMMAND_INT with ACK and retries, see
:mod:`link.commands`) and the actions built on it.  Mode names are encoded for
the autopilot and vehicle type the latest HEARTBEAT reports (:mod:`link.modes`).
"""

from __future__ import annotations

import dataclasses
import logging
import math

from . import modes
from .commands import CommandPolicy, MessageBuilder, ProgressHandler
from .dialect import MAVLinkMessage, MavResult, mavlink, message_id
from .errors import CommandFailed, LinkError
from .telemetry import Heartbeat
from .vehicle_state import VehicleState

__all__ = ["VehicleCommands"]

_log = logging.getLogger("link.vehicle")  # the vehicle handle's logger, as in link.vehicle_state

_FORCE_DISARM_MAGIC = 21196.0


class VehicleCommands(VehicleState):
    """Commanding side of a vehicle handle; see :class:`link.vehicle.Vehicle`."""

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
