"""The AUTO modes of a quadrotor: the reference its onboard position loop tracks.

Each mode moves a reference point towards a target at bounded horizontal and vertical speeds
(PX4's MPC_TKO_SPEED, MPC_XY_CRUISE, MPC_Z_V_AUTO_UP), speeding up and slowing down at
RAMP_ACCEL (a trapezoidal profile), and feeds the ramp's velocity forward:

- TAKEOFF: straight up from where it started to the takeoff altitude, then HOLD there;
- HOLD (AUTO.LOITER): the point where the mode was entered;
- LAND: horizontal hold, descent at MPC_LAND_SPEED as a velocity target until touchdown;
- RTL: climb to the return altitude (if lower), fly to home at that altitude, then LAND there;
- GOTO (an AUTO.MISSION leg, ``sitl.mission_runner``): straight to a target point at the cruise
  speed (``cruise_override``, DO_CHANGE_SPEED, replaces MPC_XY_CRUISE on GOTO legs), then it
  holds there.

World NED throughout; a NaN component of the reference leaves that axis to its velocity target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from autopilot.control.rotation import Vector3

REACHED_TOLERANCE_M = 0.15
RAMP_ACCEL = 2.0  # m/s^2


@dataclass(frozen=True)
class Speeds:
    """Speed limits of the AUTO modes [m/s]."""

    takeoff: float
    land: float
    cruise: float
    climb: float


@dataclass(frozen=True)
class Reference:
    position: Vector3  # world NED [m], NaN = free
    velocity: Vector3  # [m/s], NaN = not set
    yaw: float  # rad


class Phase(Enum):
    TAKEOFF = "takeoff"
    HOLD = "hold"
    LAND = "land"
    RTL_CLIMB = "rtl-climb"
    RTL_RETURN = "rtl-return"
    GOTO = "goto"


class Navigator:
    """Reference generator of the AUTO modes; ``step`` once per tick."""

    def __init__(self) -> None:
        self.phase = Phase.HOLD
        self._ref: list[float] = [0.0, 0.0, 0.0]
        self._target: Vector3 = (0.0, 0.0, 0.0)
        self._yaw = 0.0
        self._home: Vector3 = (0.0, 0.0, 0.0)
        self._ramp_done = True
        self._speed = (0.0, 0.0)  # of the ramp: horizontal, vertical
        self.cruise_override: float | None = None  # m/s, DO_CHANGE_SPEED of a mission (None: MPC_XY_CRUISE)

    def _start(self, phase: Phase, ref: Vector3, target: Vector3) -> None:
        self.phase = phase
        self._ref = list(ref)
        self._target = target
        self._ramp_done = False
        self._speed = (0.0, 0.0)

    def takeoff(self, position: Vector3, yaw: float, target_down: float) -> None:
        self._yaw = yaw
        self._start(Phase.TAKEOFF, position, (position[0], position[1], target_down))

    def hold(self, position: Vector3, yaw: float) -> None:
        self._yaw = yaw
        self._start(Phase.HOLD, position, position)

    def land(self, position: Vector3, yaw: float) -> None:
        self._yaw = yaw
        self._start(Phase.LAND, position, position)

    def return_to_launch(self, position: Vector3, yaw: float, home: Vector3, return_down: float) -> None:
        self._yaw = yaw
        self._home = home
        self._start(Phase.RTL_CLIMB, position, (position[0], position[1], min(position[2], return_down)))

    def goto(self, position: Vector3, yaw: float, target: Vector3) -> None:
        self._yaw = yaw
        self._start(Phase.GOTO, position, target)

    @property
    def reference(self) -> Vector3:
        """Where the reference point is now (a new leg starts here: no jump of the reference)."""
        return self._reference()

    @property
    def target(self) -> Vector3:
        return self._target

    @property
    def landing(self) -> bool:
        return self.phase is Phase.LAND

    def reached(self, position: Vector3) -> bool:
        """The reference got to its target and the vehicle is within REACHED_TOLERANCE_M of it."""
        return self._ramp_done and math.dist(position, self._target) < REACHED_TOLERANCE_M

    def _reference(self) -> Vector3:
        return self._ref[0], self._ref[1], self._ref[2]

    def step(self, dt: float, position: Vector3, speeds: Speeds) -> Reference:
        """Advance the reference by ``dt`` for a vehicle at ``position``."""
        if self.phase is Phase.LAND:
            return Reference((self._target[0], self._target[1], math.nan), (0.0, 0.0, speeds.land), self._yaw)
        if self.phase is Phase.TAKEOFF and self.reached(position):
            self.phase = Phase.HOLD
        elif self.phase is Phase.RTL_CLIMB and self.reached(position):
            self._start(Phase.RTL_RETURN, self._reference(), (self._home[0], self._home[1], self._target[2]))
        elif self.phase is Phase.RTL_RETURN and self.reached(position):
            self._start(Phase.LAND, self._reference(), (self._home[0], self._home[1], self._target[2]))
            return self.step(dt, position, speeds)
        override = self.cruise_override if self.phase is Phase.GOTO else None
        horizontal = speeds.cruise if override is None else override
        vertical = speeds.takeoff if self.phase is Phase.TAKEOFF else speeds.climb
        velocity = self._advance_ramp(dt, horizontal, vertical)
        return Reference((self._ref[0], self._ref[1], self._ref[2]), velocity, self._yaw)

    def _advance_ramp(self, dt: float, horizontal: float, vertical: float) -> Vector3:
        ref, target = self._ref, self._target
        dx, dy, dz = target[0] - ref[0], target[1] - ref[1], target[2] - ref[2]
        dh = math.hypot(dx, dy)
        speed_h = _ramp_speed(self._speed[0], dh, horizontal, dt)
        speed_v = _ramp_speed(self._speed[1], abs(dz), vertical, dt)
        self._speed = (speed_h, speed_v)
        step_h, step_v = min(dh, speed_h * dt), min(abs(dz), speed_v * dt)
        vx, vy = (dx / dh * step_h / dt, dy / dh * step_h / dt) if dh > 0.0 else (0.0, 0.0)
        vz = math.copysign(step_v, dz) / dt
        self._ramp_done = step_h >= dh and step_v >= abs(dz)
        if self._ramp_done:
            self._ref = list(target)
        else:
            ref[0] += vx * dt
            ref[1] += vy * dt
            ref[2] += vz * dt
        return (vx, vy, vz)


def _ramp_speed(speed: float, distance: float, limit: float, dt: float) -> float:
    """Next speed of a ramp ``distance`` from its target: up at RAMP_ACCEL to ``limit``, down to stop there."""
    return max(min(limit, speed + RAMP_ACCEL * dt, math.sqrt(2.0 * RAMP_ACCEL * distance)), RAMP_ACCEL * dt)
