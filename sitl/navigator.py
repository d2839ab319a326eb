"""The AUTO modes of a quadrotor: the reference its onboard position loop tracks.

Each mode moves a reference point towards a target with a jerk-limited trajectory, as PX4's
FlightTaskAuto does with its VelocitySmoothing: speed bounded (MPC_TKO_SPEED, MPC_XY_CRUISE,
MPC_Z_V_AUTO_UP), acceleration bounded (MPC_ACC_HOR, vertically MPC_ACC_DOWN_MAX) and changing
at most at MPC_JERK_AUTO, braking so that it stops at the target; its velocity and acceleration
are fed forward to PX4's position controller (``sitl.px4_position``).  The horizontal plane is
shaped as one 2-D motion, the vertical on its own.

- TAKEOFF: straight up from where it started to the takeoff altitude, then HOLD there;
- HOLD (AUTO.LOITER): where the vehicle stops, braking from its velocity when the mode was entered;
- LAND: horizontal hold as HOLD, descent at MPC_LAND_SPEED as a velocity target until touchdown;
- RTL: climb to the return altitude (if lower), fly to home at that altitude, then LAND there;
- GOTO (an AUTO.MISSION leg, ``sitl.mission_runner``): straight to a target point at the cruise
  speed (``cruise_override``, DO_CHANGE_SPEED, replaces MPC_XY_CRUISE on GOTO legs), then it
  holds there.

A leg that starts from the navigator's own reference continues its motion; one that starts from
the vehicle's position (a mode switch, a failsafe) starts from the vehicle's velocity (the
``velocity`` callable the navigator is built with), so that a cut-short leg is braked out of, not
jerked back.  World NED throughout; a NaN component of the reference leaves that axis to its
velocity target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Callable
from enum import Enum

from autopilot.control.rotation import Vector3

REACHED_TOLERANCE_M = 0.15
ACC_HOR = 3.0  # MPC_ACC_HOR, m/s^2
ACC_VERT = 3.0  # MPC_ACC_DOWN_MAX (MPC_ACC_UP_MAX is 4), m/s^2
JERK = 4.0  # MPC_JERK_AUTO, m/s^3
SNAP_M = 0.005  # the trajectory ends on its target closer than this ...
SNAP_MPS = 0.02  # ... and slower than this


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
        self._ref: list[float] = [0.0, 0.0, 0.0]
        self._vel: list[float] = [0.0, 0.0, 0.0]
        self._acc: list[float] = [0.0, 0.0, 0.0]
        self._target: Vector3 = (0.0, 0.0, 0.0)
        self._yaw = 0.0
        self._home: Vector3 = (0.0, 0.0, 0.0)
        self._done = (True, True)  # horizontal, vertical trajectory at its target
        self.cruise_override: float | None = None  # m/s, DO_CHANGE_SPEED of a mission (None: MPC_XY_CRUISE)

    def _start(self, phase: Phase, ref: Vector3, target: Vector3) -> None:
        self.phase = phase
        if math.dist(ref, self._reference()) > 1e-9:  # from the vehicle: its velocity, no acceleration yet
            self._ref = list(ref)
            self._vel = list(self._vehicle_velocity())
            self._acc = [0.0, 0.0, 0.0]
        self._target = target
        self._done = (False, False)

    def _stopping_point(self, position: Vector3) -> Vector3:
        """Where a vehicle at ``position`` with the measured velocity stops braking as the trajectory does."""
        if math.dist(position, self._reference()) <= 1e-9:
            vel = self._vel
        else:
            vel = list(self._vehicle_velocity())
        vh = math.hypot(vel[0], vel[1])
        dh = _stopping_distance(vh, ACC_HOR)
        n = position[0] + (vel[0] / vh * dh if vh > 0.0 else 0.0)
        e = position[1] + (vel[1] / vh * dh if vh > 0.0 else 0.0)
        return n, e, position[2] + math.copysign(_stopping_distance(abs(vel[2]), ACC_VERT), vel[2])

    def takeoff(self, position: Vector3, yaw: float, target_down: float) -> None:
        self._yaw = yaw
        self._start(Phase.TAKEOFF, position, (position[0], position[1], target_down))

    def hold(self, position: Vector3, yaw: float) -> None:
        self._yaw = yaw
        self._start(Phase.HOLD, position, self._stopping_point(position))

    def land(self, position: Vector3, yaw: float) -> None:
        self._yaw = yaw
        stop = self._stopping_point(position)
        self._start(Phase.LAND, position, (stop[0], stop[1], position[2]))

    def return_to_launch(self, position: Vector3, yaw: float, home: Vector3, return_down: float) -> None:
        self._yaw = yaw
        self._home = home
        stop = self._stopping_point(position)
        self._start(Phase.RTL_CLIMB, position, (stop[0], stop[1], min(stop[2], return_down)))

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
        return all(self._done) and math.dist(position, self._target) < REACHED_TOLERANCE_M

    def _reference(self) -> Vector3:
        return self._ref[0], self._ref[1], self._ref[2]

    def _vehicle_velocity(self) -> Vector3:
        return (0.0, 0.0, 0.0) if self._velocity is None else self._velocity()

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
        done_h = _shape(self._ref, self._vel, self._acc, self._target, (0, 1), horizontal, ACC_HOR, dt)
        if self.phase is Phase.LAND:
            self._done = (done_h, True)
            return Reference((self._ref[0], self._ref[1], math.nan), (self._vel[0], self._vel[1], speeds.land),
                             self._yaw, (self._acc[0], self._acc[1], 0.0))
        done_v = _shape(self._ref, self._vel, self._acc, self._target, (2,), vertical, ACC_VERT, dt)
        self._done = (done_h, done_v)
        return Reference(self._reference(), (self._vel[0], self._vel[1], self._vel[2]), self._yaw,
                         (self._acc[0], self._acc[1], self._acc[2]))


def _stopping_distance(speed: float, acc: float) -> float:
    """Distance a jerk-limited brake (JERK, at most ``acc``) from ``speed`` with no acceleration takes."""
    if speed <= acc * acc / JERK:
        return speed * math.sqrt(speed / JERK)
    return speed * speed / (2.0 * acc) + speed * acc / (2.0 * JERK)


def _braking_speed(distance: float, acc: float) -> float:
    """The largest speed that still stops within ``distance`` (inverse of ``_stopping_distance``, upper branch)."""
    a2j = acc * acc / JERK
    return 0.5 * (-a2j + math.sqrt(a2j * a2j + 8.0 * acc * distance))


def _shape(ref: list[float], vel: list[float], acc: list[float], target: Vector3, axes: tuple[int, ...],
           limit: float, acc_max: float, dt: float) -> bool:
    """One jerk-limited step of ``axes`` of (ref, vel, acc) towards ``target``; True when it is there."""
    delta = [target[i] - ref[i] for i in axes]
    distance = math.sqrt(sum(d * d for d in delta))
    speed = math.sqrt(sum(vel[i] * vel[i] for i in axes))
    if distance < SNAP_M and speed < SNAP_MPS:
        for i in axes:
            ref[i], vel[i], acc[i] = target[i], 0.0, 0.0
        return True
    # braking curve, less what the current acceleration towards the target still adds
    along = sum(acc[i] * d for i, d in zip(axes, delta)) / distance if distance > 0.0 else 0.0
    extra = speed * along / JERK if along > 0.0 else 0.0
    wanted = min(limit, _braking_speed(max(distance - extra, 0.0), acc_max))
    error = [(d / distance * wanted if distance > 0.0 else 0.0) - vel[i] for i, d in zip(axes, delta)]
    e = math.sqrt(sum(x * x for x in error))
    a_want = min(math.sqrt(2.0 * JERK * e), acc_max)  # reaches the wanted speed with no acceleration left
    change = [(x / e * a_want if e > 0.0 else 0.0) - acc[i] for i, x in zip(axes, error)]
    c = math.sqrt(sum(x * x for x in change))
    scale = min(1.0, JERK * dt / c) if c > 0.0 else 0.0
    for i, x in zip(axes, change):
        acc[i] += x * scale
        vel[i] += acc[i] * dt
    new_speed = math.sqrt(sum(vel[i] * vel[i] for i in axes))
    cap = max(limit, speed)  # never faster than the limit (or than it already was: braking from above)
    for i in axes:
        if new_speed > cap:
            vel[i] *= cap / new_speed
        ref[i] += vel[i] * dt
    return False
