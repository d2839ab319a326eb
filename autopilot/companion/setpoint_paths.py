"""How the loop's setpoints reach one vehicle: one ``SetpointPath`` per autopilot and vehicle kind.

================================  ======================  =====================================
path                              offboard / hold / land  setpoints
================================  ======================  =====================================
``Px4QuadAttitude``               OFFBOARD / AUTO.LOITER  SET_ATTITUDE_TARGET (q, thrust 0..1)
                                  / AUTO.LAND
``Px4RoverVelocity``              OFFBOARD / AUTO.LOITER  SET_POSITION_TARGET_LOCAL_NED, BODY_NED
                                                          forward speed + yaw rate
``ArduCopterGuidedNoGpsAttitude`` GUIDED_NOGPS / BRAKE    SET_ATTITUDE_TARGET; GUID_OPTIONS bit 3
                                  / LAND                  checked before streaming
``ArduRoverVelocity``             GUIDED / HOLD           as the PX4 rover
================================  ======================  =====================================

The modes come from link's tables (``flight_modes``).  A path is created with the vehicle,
``prepare``\\ d (checks before anything streams), ``open``\\ ed (its stream starts), fed one
loop setpoint row (``autopilot.control.loop`` ``SP_*``) per tick with ``send`` and ``close``\\ d
once its vehicle was switched away from offboard (or lost).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from autopilot.control.loop import SP_PITCH, SP_ROLL, SP_ROVER_SPEED, SP_ROVER_YAW_RATE, SP_THRUST, SP_YAW
from autopilot.control.rotation import euler_to_quaternion
from link import AttitudeStream, SetpointStream, UnsupportedVehicle, Vehicle, VelocityFrame, VelocityStream, mavlink

from .flight_modes import FlightModes, check_thrust_semantics, flight_modes


class SetpointPath(ABC):
    """One vehicle's setpoint stream and the flight modes the phases switch it to."""

    def __init__(self, name: str, vehicle: Vehicle, modes: FlightModes) -> None:
        self.name = name
        self.vehicle = vehicle
        self.modes = modes
        self.stream: SetpointStream | None = None

    async def prepare(self) -> None:  # noqa: B027 - an optional hook: most paths need no check
        """Checks before streaming (``FlightError`` if the vehicle cannot fly these setpoints)."""

    @abstractmethod
    def open(self, rate_hz: float) -> None:
        """Start the setpoint stream (re-sent at ``rate_hz`` until the first ``send``)."""

    @abstractmethod
    def _update(self, sp: np.ndarray) -> None:
        """Load setpoint row ``sp`` into the open stream."""

    @property
    def is_open(self) -> bool:
        return self.stream is not None

    def send(self, sp: np.ndarray) -> None:
        """Send setpoint row ``sp`` now (nothing once closed)."""
        if self.stream is None:
            return
        self._update(sp)
        self.stream.send_now()

    def close(self) -> None:
        """Stop the stream (idempotent): the autopilot's offboard-loss failsafe covers what follows."""
        if self.stream is not None:
            self.stream.stop()
            self.stream = None


class QuadAttitude(SetpointPath):
    """Attitude quaternion + normalised collective thrust (SET_ATTITUDE_TARGET)."""

    stream: AttitudeStream | None

    def open(self, rate_hz: float) -> None:
        self.stream = self.vehicle.stream_attitude(rate_hz)

    def _update(self, sp: np.ndarray) -> None:
        assert self.stream is not None
        q = euler_to_quaternion(float(sp[SP_ROLL]), float(sp[SP_PITCH]), float(sp[SP_YAW]))
        self.stream.update(q, min(max(float(sp[SP_THRUST]), 0.0), 1.0))


class RoverVelocity(SetpointPath):
    """Body-frame forward speed + yaw rate (SET_POSITION_TARGET_LOCAL_NED, MAV_FRAME_BODY_NED)."""

    stream: VelocityStream | None

    def open(self, rate_hz: float) -> None:
        self.stream = self.vehicle.stream_velocity(rate_hz, VelocityFrame.BODY_NED)

    def _update(self, sp: np.ndarray) -> None:
        assert self.stream is not None
        self.stream.update((float(sp[SP_ROVER_SPEED]), 0.0, 0.0), yaw_rate=float(sp[SP_ROVER_YAW_RATE]))


class Px4QuadAttitude(QuadAttitude):
    """A PX4 multicopter in OFFBOARD on attitude setpoints."""


class Px4RoverVelocity(RoverVelocity):
    """A PX4 rover in OFFBOARD on velocity setpoints."""


class ArduCopterGuidedNoGpsAttitude(QuadAttitude):
    """An ArduPilot Copter in GUIDED_NOGPS on attitude setpoints; thrust must be read as thrust."""

    async def prepare(self) -> None:
        await check_thrust_semantics(self.name, self.vehicle, is_quad=True)


class ArduRoverVelocity(RoverVelocity):
    """An ArduPilot Rover in GUIDED on velocity setpoints."""


PATHS: dict[tuple[int, bool], type[SetpointPath]] = {  # (MAV_AUTOPILOT, mission vehicle is a quad)
    (mavlink.MAV_AUTOPILOT_PX4, True): Px4QuadAttitude,
    (mavlink.MAV_AUTOPILOT_PX4, False): Px4RoverVelocity,
    (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, True): ArduCopterGuidedNoGpsAttitude,
    (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, False): ArduRoverVelocity,
}


def setpoint_path(name: str, vehicle: Vehicle, is_quad: bool) -> SetpointPath:
    """The path for ``vehicle`` from its HEARTBEAT (``link.UnsupportedVehicle`` for other autopilots)."""
    heartbeat = vehicle.heartbeat
    assert heartbeat is not None, f"{name}: no HEARTBEAT yet"
    modes = flight_modes(heartbeat, is_quad)  # raises for unsupported autopilots and vehicle types
    path = PATHS.get((heartbeat.autopilot, is_quad))
    if path is None:
        raise UnsupportedVehicle(f"{name}: no setpoint path for autopilot {heartbeat.autopilot}")
    return path(name, vehicle, modes)
