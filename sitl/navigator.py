"""The AUTO modes of a quadrotor: the reference its onboard position loop tracks.

Each mode moves a reference point towards a target with a smooth, jerk-bounded trajectory, as
PX4's FlightTaskAuto does with its VelocitySmoothing: a trapezoidal speed profile (speed bounded
by MPC_TKO_SPEED, MPC_XY_CRUISE, MPC_Z_V_AUTO_UP; acceleration RAMP_ACCEL, PX4's MPC_ACC_HOR)
that stops exactly at the target, smoothed by a critically damped second-order filter
(SMOOTHING_RADPS), whose position, velocity and acceleration are fed to PX4's position controller
(``sitl.px4_position``).  The filter keeps the acceleration continuous (its jerk is at most about
SMOOTHING_RADPS * RAMP_ACCEL / e, near PX4's MPC_JERK_AUTO of 4 m/s^3) and, its impulse response
being non-negative, never carries a leg past its target.

- TAKEOFF: straight up from where it started to the takeoff altitude, then HOLD there;
- HOLD (AUTO.LOITER): the point where the mode was entered (the filter brakes into it from the
  vehicle's velocity and comes back: about v / (SMOOTHING_RADPS e) past it);
- LAND: horizontal hold as HOLD, descent at MPC_LAND_SPEED as a velocity target (reached at
  RAMP_ACCEL, fed forward) until touchdown;
- RTL: climb to the return altitude (if lower), fly to home at that altitude, then LAND there;
- GOTO (an AUTO.MISSION leg, ``sitl.mission_runner``): straight to a target point at the cruise
  speed (``cruise_override``, DO_CHANGE_SPEED, replaces MPC_XY_CRUISE on GOTO legs), then it
  holds there.

A leg that starts from the navigator's own reference continues its motion; one that starts from
the vehicle's position (a mode switch, a failsafe) starts the filter at the vehicle's velocity
(the ``velocity`` callable the navigator is built with), so that a cut-short leg is braked out
of, not jerked back.  World NED throughout; a NaN component of the reference leaves that axis to
its velocity target.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

from autopilot.control.rotation import Vector3

REACHED_TOLERANCE_M = 0.15
RAMP_ACCEL = 3.0  # m/s^2, PX4's MPC_ACC_HOR
SMOOTHING_RADPS = 3.5  # rad/s, natural frequency of the critically damped smoothing filter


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
    acceleration: Vector3 = (math.nan, math.nan, math.nan)  # [m/s^2] feed-forward, NaN = not set


class Phase(Enum):
    TAKEOFF = "takeoff"
    HOLD = "hold"
    LAND = "land"
    RTL_CLIMB = "rtl-climb"
    RTL_RETURN = "rtl-return"
    GOTO = "goto"


class Navigator:
    """Reference generator of the AUTO modes; ``step`` once per tick."""

    def __init__(self, velocity: Callable[[], Vector3] | None = None) -> None:
        self._velocity = velocity  # the vehicle's velocity now (None: at rest)
        self.phase = Phase.HOLD
        self._ref: list[float] = [0.0, 0.0, 0.0]  # the trapezoidal profile's point
        self._pos: list[float] = [0.0, 0.0, 0.0]  # the smoothed reference ...
        self._vel: list[float] = [0.0, 0.0, 0.0]  # ... its velocity
        self._target: Vector3 = (0.0, 0.0, 0.0)
        self._yaw = 0.0
        self._home: Vector3 = (0.0, 0.0, 0.0)
        self._ramp_done = True
        self._speed = (0.0, 0.0)  # of the ramp: horizontal, vertical
        self._land_speed = 0.0  # m/s, the descent's velocity target, ramping to MPC_LAND_SPEED
        self.cruise_override: float | None = None  # m/s, DO_CHANGE_SPEED of a mission (None: MPC_XY_CRUISE)

    def _start(self, phase: Phase, ref: Vector3, target: Vector3) -> None:
        self.phase = phase
        if math.dist(ref, self._reference()) > 1e-9:  # from the vehicle: the filter at its state
            self._ref = list(ref)
            self._pos = list(ref)
            self._vel = list(self._vehicle_velocity())
        self._target = target
        self._ramp_done = False
        self._speed = (0.0, 0.0)
        self._land_speed = self._vel[2]  # a descent starts from the vertical velocity it has

    def _vehicle_velocity(self) -> Vector3:
        return (0.0, 0.0, 0.0) if self._velocity is None else self._velocity()

    def takeoff(self, position: Vector3, yaw: float, target_down: float) -> None:
        self._yaw = yaw
        self._start(Phase.TAKEOFF, position, (position[0], position[1], target_down))

    def hold(self, position: Vector3, yaw: float) -> None:
        self._yaw = yaw
        self._start(Phase.HOLD, position, position)  # the filter brakes from the vehicle's velocity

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
        if self.phase is Phase.TAKEOFF and self.reached(position):
            self.phase = Phase.HOLD
        elif self.phase is Phase.RTL_CLIMB and self.reached(position):
            self._start(Phase.RTL_RETURN, self._reference(), (self._home[0], self._home[1], self._target[2]))
        elif self.phase is Phase.RTL_RETURN and self.reached(position):
            self._start(Phase.LAND, self._reference(), (self._home[0], self._home[1], self._target[2]))
        override = self.cruise_override if self.phase is Phase.GOTO else None
        horizontal = speeds.cruise if override is None else override
        vertical = speeds.takeoff if self.phase is Phase.TAKEOFF else speeds.climb
        self._advance_ramp(dt, horizontal, vertical)
        acc = self._smooth(dt)
        pos, vel = self._pos, self._vel
        if self.phase is Phase.LAND:
            change = min(max(speeds.land - self._land_speed, -RAMP_ACCEL * dt), RAMP_ACCEL * dt)
            self._land_speed += change
            return Reference((pos[0], pos[1], math.nan), (vel[0], vel[1], self._land_speed), self._yaw,
                             (acc[0], acc[1], change / dt if dt > 0.0 else 0.0))
        return Reference((pos[0], pos[1], pos[2]), (vel[0], vel[1], vel[2]), self._yaw, acc)

    def _smooth(self, dt: float) -> Vector3:
        """One step of the critically damped filter of the ramp point; its acceleration."""
        w = SMOOTHING_RADPS
        acc = [w * w * (self._ref[i] - self._pos[i]) - 2.0 * w * self._vel[i] for i in range(3)]
        for i in range(3):  # semi-implicit Euler
            self._vel[i] += acc[i] * dt
            self._pos[i] += self._vel[i] * dt
        return acc[0], acc[1], acc[2]

    def _advance_ramp(self, dt: float, horizontal: float, vertical: float) -> None:
        ref, target = self._ref, self._target
        dx, dy, dz = target[0] - ref[0], target[1] - ref[1], target[2] - ref[2]
        dh = math.hypot(dx, dy)
        speed_h = _ramp_speed(self._speed[0], dh, horizontal, dt)
        speed_v = _ramp_speed(self._speed[1], abs(dz), vertical, dt)
        self._speed = (speed_h, speed_v)
        step_h, step_v = min(dh, speed_h * dt), min(abs(dz), speed_v * dt)
        self._ramp_done = step_h >= dh and step_v >= abs(dz)
        if self._ramp_done:
            self._ref = list(target)
            return
        if dh > 0.0:
            ref[0] += dx / dh * step_h
            ref[1] += dy / dh * step_h
        ref[2] += math.copysign(step_v, dz)


def _ramp_speed(speed: float, distance: float, limit: float, dt: float) -> float:
    """Next speed of a ramp ``distance`` from its target: up at RAMP_ACCEL to ``limit``, down to stop there."""
    return max(min(limit, speed + RAMP_ACCEL * dt, math.sqrt(2.0 * RAMP_ACCEL * distance)), RAMP_ACCEL * dt)
