"""Offboard setpoints: SET_ATTITUDE_TARGET and SET_POSITION_TARGET_LOCAL_NED as a model flies them.

Attitude targets: quaternion (w, x, y, z) of the FRD body in LOCAL_NED -> ZYX Euler setpoint,
normalised thrust, body-rate feed-forward for the rates the type mask does not ignore; with
ATTITUDE_IGNORE they are body-rate + thrust setpoints.  THROTTLE_IGNORE keeps the last thrust.

Position targets: per axis position / velocity / acceleration, yaw and yaw rate per type mask
(ignored = NaN, as PX4's trajectory setpoint).  Frames, as PX4 reads them:

=====================  ===========================  ==============================
frame                  position                     velocity, acceleration
=====================  ===========================  ==============================
LOCAL_NED              local NED                    NED
LOCAL_OFFSET_NED       offset from the vehicle      NED
BODY_NED               local NED                    heading frame (forward, right)
BODY_OFFSET_NED, FRD   offset, heading frame        heading frame
=====================  ===========================  ==============================

A rover drives (u_r, omega_r) = (forward velocity, yaw rate) from a heading-frame velocity, or
the (70) inversion of a NED velocity of its controlled point; it takes no position targets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.rotation import Vector3, heading_frame_to_ned, quaternion_to_euler

SETPOINT_MESSAGES = frozenset({"SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED"})

_ATT_RATE_IGNORE = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
                    mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
                    mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
_POS_IGNORE = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE,
               mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE)
_VEL_IGNORE = (mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE,
               mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
_ACC_IGNORE = (mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE, mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE,
               mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE)

# frame -> (position is an offset from the vehicle, vectors are in the heading frame, position too)
_FRAMES: dict[int, tuple[bool, bool, bool]] = {
    mavlink.MAV_FRAME_LOCAL_NED: (False, False, False),
    mavlink.MAV_FRAME_LOCAL_OFFSET_NED: (True, False, False),
    mavlink.MAV_FRAME_BODY_NED: (False, True, False),
    mavlink.MAV_FRAME_BODY_OFFSET_NED: (True, True, True),
    mavlink.MAV_FRAME_BODY_FRD: (True, True, True),
}
HEADING_FRAMES = frozenset(f for f, (_, heading, _) in _FRAMES.items() if heading)


@dataclass(frozen=True)
class AttitudeSetpoint:
    euler: Vector3  # rad
    thrust: float  # normalised
    rate_ff: Vector3  # body rates [rad/s]


@dataclass(frozen=True)
class BodyRateSetpoint:
    rates: Vector3  # rad/s
    thrust: float


@dataclass(frozen=True)
class PositionSetpoint:
    position: Vector3  # world NED [m], NaN = not set
    velocity: Vector3  # NED [m/s]
    acceleration: Vector3  # NED [m/s^2]
    yaw: float  # rad
    yaw_rate: float  # rad/s


@dataclass(frozen=True)
class DriveSetpoint:
    speed: float  # u_r [m/s]
    yaw_rate: float  # omega_r [rad/s]


Setpoint = AttitudeSetpoint | BodyRateSetpoint | PositionSetpoint | DriveSetpoint


@dataclass(frozen=True)
class Pose:
    """What frame conversions need to know about the vehicle (world NED)."""

    position: Vector3
    yaw: float
    local_origin: Vector3


def _masked(values: tuple[float, float, float], mask: int, bits: tuple[int, int, int]) -> Vector3:
    x, y, z = (math.nan if mask & bit else float(v) for v, bit in zip(values, bits, strict=True))
    return x, y, z


def _from_heading_frame(yaw: float, v: Vector3) -> Vector3:
    """``v`` from the heading frame to NED; a horizontal component that is not set counts as 0 if the other is."""
    if math.isnan(v[0]) and math.isnan(v[1]):
        return v
    x, y = (0.0 if math.isnan(c) else c for c in v[:2])
    return heading_frame_to_ned(yaw, (x, y, v[2]))


def _has_infinity(*vectors: Vector3) -> bool:
    return any(math.isinf(c) for v in vectors for c in v)


def attitude_target(msg: Any, previous_thrust: float) -> AttitudeSetpoint | BodyRateSetpoint | None:
    """The setpoint of a SET_ATTITUDE_TARGET, or None when it sets nothing usable."""
    mask = msg.type_mask
    rates = _masked((msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate), mask, _ATT_RATE_IGNORE)
    if _has_infinity(rates):
        return None
    rate_x, rate_y, rate_z = (0.0 if math.isnan(r) else r for r in rates)
    thrust = previous_thrust if mask & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE else float(msg.thrust)
    if not math.isfinite(thrust):
        return None  # outside [0, 1]: rejected by sitl.limits
    if mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
        if all(math.isnan(r) for r in rates):
            return None
        return BodyRateSetpoint((rate_x, rate_y, rate_z), thrust)
    try:
        euler = quaternion_to_euler(tuple(msg.q))
    except ValueError:
        return None
    return AttitudeSetpoint(euler, thrust, (rate_x, rate_y, rate_z))


def position_target(msg: Any, pose: Pose) -> PositionSetpoint | None:
    """The setpoint of a SET_POSITION_TARGET_LOCAL_NED for a quadrotor, or None (unknown frame, nothing set)."""
    frame = _FRAMES.get(msg.coordinate_frame)
    if frame is None or msg.type_mask & mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET:
        return None
    offset, heading, position_in_heading = frame
    mask = msg.type_mask
    pos = _masked((msg.x, msg.y, msg.z), mask, _POS_IGNORE)
    vel = _masked((msg.vx, msg.vy, msg.vz), mask, _VEL_IGNORE)
    acc = _masked((msg.afx, msg.afy, msg.afz), mask, _ACC_IGNORE)
    if all(math.isnan(v) for v in (*pos, *vel, *acc)) or _has_infinity(pos, vel, acc):
        return None
    if heading:
        vel = _from_heading_frame(pose.yaw, vel)
        acc = _from_heading_frame(pose.yaw, acc)
    if position_in_heading:
        pos = _from_heading_frame(pose.yaw, pos)
    base = pose.position if offset else pose.local_origin
    world = (pos[0] + base[0], pos[1] + base[1], pos[2] + base[2])
    yaw = pose.yaw if mask & mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE or not math.isfinite(msg.yaw) else msg.yaw
    ignore_rate = mask & mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE or not math.isfinite(msg.yaw_rate)
    return PositionSetpoint(world, vel, acc, float(yaw), 0.0 if ignore_rate else float(msg.yaw_rate))


def drive_target(msg: Any, heading: float, point_offset: float) -> DriveSetpoint | None:
    """The (u_r, omega_r) of a SET_POSITION_TARGET_LOCAL_NED for a rover, or None without a velocity."""
    if msg.coordinate_frame not in _FRAMES:
        return None
    mask = msg.type_mask
    vx, vy, vz = _masked((msg.vx, msg.vy, msg.vz), mask, _VEL_IGNORE)
    if (math.isnan(vx) and math.isnan(vy)) or _has_infinity((vx, vy, vz)):
        return None
    vx, vy = (0.0 if math.isnan(v) else v for v in (vx, vy))
    if msg.coordinate_frame in HEADING_FRAMES:
        ignore_rate = mask & mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE or not math.isfinite(msg.yaw_rate)
        return DriveSetpoint(vx, 0.0 if ignore_rate else float(msg.yaw_rate))
    c, s = math.cos(heading), math.sin(heading)
    return DriveSetpoint(c * vx + s * vy, (-s * vx + c * vy) / point_offset)
