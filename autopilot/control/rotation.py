"""Attitude conversions at the MAVLink edge: ZYX Euler angles, quaternions, body rates.

Quaternions are Hamilton ``(w, x, y, z)`` of the FRD body in the NED world (MAVLink's attitude
quaternion: it rotates body vectors into NED).  Euler angles are ZYX (roll, pitch, yaw), the plant's
attitude coordinates; ``euler_rates`` are their time derivatives, ``body_rates`` the FRD angular
velocity (p, q, r) that MAVLink reports.
"""

from __future__ import annotations

import math

Quaternion = tuple[float, float, float, float]
Vector3 = tuple[float, float, float]


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> Quaternion:
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quaternion_to_euler(q: Quaternion) -> Vector3:
    """ZYX Euler angles of ``q`` (normalised first); ``ValueError`` for a zero or non-finite ``q``."""
    norm = math.sqrt(sum(c * c for c in q))
    if not math.isfinite(norm) or norm < 1e-6:
        raise ValueError(f"quaternion {q} is not a rotation")
    w, x, y, z = (c / norm for c in q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def body_rates(euler: Vector3, euler_rates: Vector3) -> Vector3:
    """FRD angular velocity (p, q, r) from ZYX Euler angles and their rates."""
    roll, pitch, _ = euler
    d_roll, d_pitch, d_yaw = euler_rates
    s_r, c_r = math.sin(roll), math.cos(roll)
    s_p, c_p = math.sin(pitch), math.cos(pitch)
    return (
        d_roll - s_p * d_yaw,
        c_r * d_pitch + s_r * c_p * d_yaw,
        -s_r * d_pitch + c_r * c_p * d_yaw,
    )


def euler_rates(roll: float, pitch: float, rates_frd: Vector3) -> Vector3:
    """ZYX Euler-angle rates of the FRD body rates (p, q, r) at ``roll``, ``pitch`` (inverse of
    ``body_rates``; the pitch cosine is floored at 1e-3 so it stays finite near +-90 deg)."""
    p, q, r = rates_frd
    s_r, c_r = math.sin(roll), math.cos(roll)
    c_p = max(math.cos(pitch), 1e-3)
    a = q * s_r + r * c_r
    return p + a * math.sin(pitch) / c_p, q * c_r - r * s_r, a / c_p


def ned_to_heading_frame(yaw: float, v: Vector3) -> Vector3:
    """``v`` (NED) in the frame turned by ``yaw`` about down: forward, right, down."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2])


def heading_frame_to_ned(yaw: float, v: Vector3) -> Vector3:
    """Inverse of ``ned_to_heading_frame`` (MAVLink's MAV_FRAME_BODY_NED for setpoints)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def ned_to_body(euler: Vector3, v: Vector3) -> Vector3:
    """``v`` (NED) expressed in the FRD body axes."""
    roll, pitch, yaw = euler
    x, y, z = ned_to_heading_frame(yaw, v)
    c_p, s_p = math.cos(pitch), math.sin(pitch)
    x, z = c_p * x - s_p * z, s_p * x + c_p * z
    c_r, s_r = math.cos(roll), math.sin(roll)
    return (x, c_r * y + s_r * z, -s_r * y + c_r * z)
