"""Minimal quaternion helpers (Hamilton, ``(w, x, y, z)``, body FRD -> NED rotation, as MAVLink uses)."""

from __future__ import annotations

import math

__all__ = ["Quaternion", "Vector3", "euler_to_quaternion", "normalized", "quaternion_to_euler", "rotate"]

Quaternion = tuple[float, float, float, float]
Vector3 = tuple[float, float, float]


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> Quaternion:
    """Quaternion of the aerospace (Z-Y-X) Euler angles, radians; all NaN if an angle is not finite."""
    if not (math.isfinite(roll) and math.isfinite(pitch) and math.isfinite(yaw)):
        return math.nan, math.nan, math.nan, math.nan
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quaternion_to_euler(q: Quaternion) -> Vector3:
    """Aerospace (Z-Y-X) Euler angles ``(roll, pitch, yaw)`` of a unit quaternion, radians."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def rotate(q: Quaternion, v: Vector3) -> Vector3:
    """Rotate ``v`` by unit quaternion ``q`` (body-frame vector to NED for an attitude quaternion)."""
    w, x, y, z = q
    vx, vy, vz = v
    return (
        (1 - 2 * (y * y + z * z)) * vx + 2 * (x * y - w * z) * vy + 2 * (x * z + w * y) * vz,
        2 * (x * y + w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z - w * x) * vz,
        2 * (x * z - w * y) * vx + 2 * (y * z + w * x) * vy + (1 - 2 * (x * x + y * y)) * vz,
    )


def normalized(q: Quaternion) -> Quaternion:
    """``q`` scaled to unit norm; ``ValueError`` for a zero or non-finite quaternion."""
    norm = math.sqrt(sum(c * c for c in q))
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"quaternion {q} cannot be normalized")
    w, x, y, z = (c / norm for c in q)
    return w, x, y, z
