"""PX4's offboard signal: what a setpoint asks to control, and when OFFBOARD is available.

PX4's MAVLink receiver publishes an ``offboard_control_mode`` with every setpoint it takes, in
any mode (``src/modules/mavlink/mavlink_receiver.cpp``): SET_POSITION_TARGET_LOCAL_NED sets
``position`` / ``velocity`` / ``acceleration`` for the vectors that are not all NaN,
SET_ATTITUDE_TARGET sets ``attitude`` (or ``body_rate`` with ATTITUDE_IGNORE).  The commander's
offboard check (``HealthAndArmingChecks/checks/offboardCheck.cpp``) makes the offboard signal
available exactly when

- the last of them is younger than COM_OF_LOSS_T (``now < timestamp + COM_OF_LOSS_T``) and sets
  at least one flag, and
- the estimates its type needs are valid: local position for ``position``, local velocity for
  ``velocity``, attitude for ``acceleration`` (the position controller flies it).

OFFBOARD requires the signal (``mode_requirements.cpp``): switching to it is refused without,
and in OFFBOARD its loss is the offboard-loss failsafe (COM_OBL_RC_ACT, ``sitl.supervision``).
No streaming duration is required: one setpoint, then the mode switch, is enough (MAVSDK's
``offboard.start()`` after one ``set_*``).  The SITL's estimate is the model's true state, so
``Estimates`` is all valid unless a test invalidates a part.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .setpoints import AttitudeSetpoint, BodyRateSetpoint, DriveSetpoint, PositionSetpoint, Setpoint


@dataclass(frozen=True)
class ControlMode:
    """PX4's ``offboard_control_mode`` flags of one setpoint."""

    position: bool = False
    velocity: bool = False
    acceleration: bool = False
    attitude: bool = False
    body_rate: bool = False

    @property
    def any(self) -> bool:
        return self.position or self.velocity or self.acceleration or self.attitude or self.body_rate


@dataclass
class Estimates:
    """Validity of the vehicle's estimates that offboard setpoints need (PX4's failsafe flags, inverted)."""

    local_position: bool = True
    local_velocity: bool = True
    attitude: bool = True


def _set(v: tuple[float, float, float]) -> bool:
    return not all(math.isnan(c) for c in v)


def control_mode(setpoint: Setpoint) -> ControlMode:
    """The flags PX4's receiver publishes for ``setpoint``."""
    if isinstance(setpoint, PositionSetpoint):
        return ControlMode(
            position=_set(setpoint.position), velocity=_set(setpoint.velocity), acceleration=_set(setpoint.acceleration)
        )
    if isinstance(setpoint, AttitudeSetpoint):
        return ControlMode(attitude=True)
    if isinstance(setpoint, BodyRateSetpoint):
        return ControlMode(body_rate=True)
    assert isinstance(setpoint, DriveSetpoint)
    return ControlMode(velocity=True)  # a rover's (speed, yaw rate): a velocity setpoint


def available(
    mode: ControlMode | None, last_us: int | None, now_us: int, loss_timeout_s: float, estimates: Estimates
) -> bool:
    """PX4's offboard check: a recent setpoint whose type has the estimate it needs."""
    if mode is None or last_us is None:
        return False
    recent = now_us < last_us + round(loss_timeout_s * 1e6)
    if not (mode.any and recent):
        return False
    return not (
        (mode.position and not estimates.local_position)
        or (mode.velocity and not estimates.local_velocity)
        or (mode.acceleration and not estimates.attitude)
    )
