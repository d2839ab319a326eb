"""ArduCopter's GUIDED / GUIDED_NOGPS targets as the SITL flies them (``ModeGuided`` in mode_guided.cpp).

Sub-modes: ``HOLD`` (entering GUIDED, a completed takeoff: the navigator holds where the copter
is), ``POSVEL`` (SET_POSITION_TARGET_LOCAL_NED, GUIDED only: the onboard position loop),
``ANGLE`` (SET_ATTITUDE_TARGET in GUIDED and GUIDED_NOGPS; entering GUIDED_NOGPS, ALT_HOLD or
STABILIZE: level at the current heading, zero climb rate).

In ``ANGLE`` the thrust field is, as in ``GCS_MAVLINK_Copter``: with GUID_OPTIONS bit 3 the
normalised collective thrust; without it a climb rate, 0.5 = hold, 1 = WPNAV_SPEED_UP up,
0 = WPNAV_SPEED_DN down, flown by a vertical position + velocity loop (``ClimbLoop``).  After
GUID_TIMEOUT (at least 0.1 s) without a new target, attitude targets become level at the
target's heading with zero climb rate (and thrust-as-thrust is dropped until the next target),
velocity / acceleration targets stop (position targets do not time out).  Landed with no
positive climb rate or thrust the motors idle; a positive one takes off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

from autopilot.control.rotation import Vector3

from ..setpoints import AttitudeSetpoint, BodyRateSetpoint, PositionSetpoint
from ..vehicle_model import QuadModel
from .params import climb_speeds, guid_thrust_as_thrust, guided_timeout_s

if TYPE_CHECKING:
    from .firmware import ArduPilotFirmware

GRAVITY = 9.80665
POS_Z_P = 1.0  # PSC_POSZ_P [1/s]
VEL_Z_P = 5.0  # PSC_VELZ_P [1/s]
VEL_Z_I = 2.0  # integral of the velocity error [1/s^2]
ALT_ERROR_MAX = 1.0  # m, the altitude target leads the copter by at most this much


class Sub(Enum):
    HOLD = "hold"
    POSVEL = "posvel"
    ANGLE = "angle"


@dataclass
class AngleTarget:
    euler: Vector3
    rates: Vector3 | None  # body rates (attitude ignored), or the feed-forward with ``euler``
    attitude: bool  # False: body-rate target
    value: float  # thrust (use_thrust) or climb rate [m/s, up]
    use_thrust: bool


class ClimbLoop:
    """Climb rate -> collective thrust: altitude target integrated from the rate, P on altitude, PI on speed."""

    def __init__(self) -> None:
        self.target_up = 0.0
        self.integral = 0.0

    def reset(self, altitude_up: float) -> None:
        self.target_up = altitude_up
        self.integral = 0.0

    def thrust(self, climb: float, altitude_up: float, speed_up: float, hover: float, euler: Vector3,
               dt: float) -> float:
        self.target_up += climb * dt
        self.target_up = min(max(self.target_up, altitude_up - ALT_ERROR_MAX), altitude_up + ALT_ERROR_MAX)
        error = climb + POS_Z_P * (self.target_up - altitude_up) - speed_up
        self.integral = min(max(self.integral + VEL_Z_I * error * dt, -0.5 * GRAVITY), 0.5 * GRAVITY)
        accel = VEL_Z_P * error + self.integral
        tilt = max(math.cos(euler[0]) * math.cos(euler[1]), 0.5)
        return min(max(hover * (1.0 + accel / GRAVITY) / tilt, 0.0), 1.0)


class CopterGuided:
    """One ArduCopter's guided-mode targets and their control."""

    def __init__(self, firmware: ArduPilotFirmware) -> None:
        self._fw = firmware
        self.sub = Sub.HOLD
        self.angle: AngleTarget | None = None
        self.position: PositionSetpoint | None = None
        self.updated_us = 0
        self.climb = ClimbLoop()
        self.timed_out = False
        self._flown: PositionSetpoint | None = None

    def hold(self) -> None:
        self.sub = Sub.HOLD
        self._flown = None

    def angle_start(self) -> None:
        """Level at the current heading, zero climb rate (ModeGuided::angle_control_start)."""
        model = self._model
        self.sub = Sub.ANGLE
        self.angle = AngleTarget((0.0, 0.0, model.yaw), (0.0, 0.0, 0.0), True, 0.0, False)
        self.updated_us = self._fw.clock.now_us
        self.climb.reset(-model.position_ned[2])

    def on_attitude(self, sp: AttitudeSetpoint | BodyRateSetpoint) -> None:
        """SET_ATTITUDE_TARGET (already within the SITL's limits): thrust read per GUID_OPTIONS now."""
        if self.sub is not Sub.ANGLE:
            self.angle_start()
        fw = self._fw
        use_thrust = guid_thrust_as_thrust(fw.params)
        if use_thrust:
            value = sp.thrust
        else:
            up, down = climb_speeds(fw.params)
            value = (sp.thrust - 0.5) * 2.0 * (up if sp.thrust >= 0.5 else down)
        previous = self.angle
        if previous is not None and previous.use_thrust and not use_thrust:
            self.climb.reset(-self._model.position_ned[2])
        if isinstance(sp, AttitudeSetpoint):
            self.angle = AngleTarget(sp.euler, sp.rate_ff, True, value, use_thrust)
        else:
            self.angle = AngleTarget(self._model.kinematics().euler, sp.rates, False, value, use_thrust)
        self.updated_us = fw.clock.now_us
        self.timed_out = False

    def on_position(self, sp: PositionSetpoint) -> None:
        self.sub = Sub.POSVEL
        self.position = sp
        self.updated_us = self._fw.clock.now_us
        self.timed_out = False

    @property
    def _model(self) -> QuadModel:
        model = self._fw.model
        assert isinstance(model, QuadModel)
        return model

    def control(self) -> bool:
        """Give the model this tick's targets; False: nothing to fly here (the navigator holds)."""
        fw = self._fw
        expired = fw.clock.now_us - self.updated_us > guided_timeout_s(fw.params) * 1e6
        if self.sub is Sub.POSVEL:
            return self._posvel(expired)
        if self.sub is Sub.ANGLE:
            self._angle(expired)
            return True
        return False

    def _posvel(self, expired: bool) -> bool:
        sp, model = self.position, self._model
        if sp is None:
            return False
        if expired and not self.timed_out and any(not math.isnan(v) for v in (*sp.velocity, *sp.acceleration)):
            self.timed_out = True  # velocity and acceleration to zero: stop where the copter is
            nan = math.nan
            here = tuple(p if not math.isnan(p) else h for p, h in zip(sp.position, model.position_ned, strict=True))
            self.position = sp = PositionSetpoint((here[0], here[1], here[2]), (0.0, 0.0, 0.0), (nan, nan, nan),
                                                  sp.yaw, 0.0)
        if self._fw.landed and not self._wants_up(sp):
            model.idle()
            self._flown = None
        elif sp is not self._flown:  # a new target (the model integrates its yaw rate)
            model.position(sp.position, sp.velocity, sp.acceleration, sp.yaw, sp.yaw_rate)
            self._flown = sp
        return True

    def _wants_up(self, sp: PositionSetpoint) -> bool:
        model = self._model
        return ((not math.isnan(sp.position[2]) and sp.position[2] < model.position_ned[2] - 0.05)
                or (not math.isnan(sp.velocity[2]) and sp.velocity[2] < 0.0))

    def _angle(self, expired: bool) -> None:
        fw, model, target = self._fw, self._model, self.angle
        assert target is not None
        if expired and not self.timed_out:
            self.timed_out = True
            if target.use_thrust:
                self.climb.reset(-model.position_ned[2])
            self.angle = target = AngleTarget((0.0, 0.0, target.euler[2]), (0.0, 0.0, 0.0), True, 0.0, False)
        up, down = climb_speeds(fw.params)
        value = target.value if target.use_thrust else min(max(target.value, -down), up)
        if fw.landed and value <= 0.0:
            model.idle()
            self.climb.reset(-model.position_ned[2])
            return
        if target.use_thrust:
            thrust = value
        else:
            k = model.kinematics()
            thrust = self.climb.thrust(value, -k.position[2], -k.velocity[2], fw.params["MOT_THST_HOVER"], k.euler,
                                       fw.clock.tick_s)
        rates = target.rates or (0.0, 0.0, 0.0)
        if target.attitude:
            model.attitude(target.euler, thrust, rates)
        else:
            model.body_rate(rates, thrust)
