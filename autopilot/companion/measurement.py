"""Telemetry to measured state: one ``M_*`` row (autopilot.control.loop) per vehicle and tick.

LOCAL_POSITION_NED gives position and velocity in the vehicle's local frame (origin where its
estimator started); ``MeasuredState.origin`` is that origin in the mission frame, so
``mission = local + origin`` (see ``align_origins``).  ATTITUDE gives roll, pitch, yaw and the FRD
body rates (p, q, r), which the loops want as ZYX Euler rates.  A rover's loops control the point
``point_offset_m`` ahead of its axle: a vehicle reporting its axle is shifted there (the bundled
SITL already reports the point, offset 0); its ``M_SPEED`` is the forward speed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pymap3d

from autopilot.control.loop import M_EUL, M_POS, M_RATE, M_SPEED, M_VEL
from autopilot.control.rotation import Vector3, euler_rates
from link import Attitude, Home, PositionNed

assert (M_POS, M_VEL, M_EUL, M_RATE, M_SPEED) == (0, 3, 6, 9, 12), "MeasuredState.fill writes the row in order"



class MeasuredState:
    """Turns one vehicle's latest telemetry into its ``M_*`` row in the mission frame."""

    def __init__(self, is_rover: bool, origin: Sequence[float] = (0.0, 0.0, 0.0), point_offset_m: float = 0.0) -> None:
        self.is_rover = is_rover
        self.origin = origin
        self.point_offset_m = point_offset_m if is_rover else 0.0

    @property
    def origin(self) -> Vector3:
        return self._origin

    @origin.setter
    def origin(self, value: Sequence[float]) -> None:
        x, y, z = (float(v) for v in value)
        self._origin = (x, y, z)

    def position(self, local: Vector3, yaw: float) -> Vector3:
        """Mission-frame position of a local position (a rover's: of its controlled point)."""
        (ox, oy, oz), a = self._origin, self.point_offset_m
        return local[0] + ox + a * math.cos(yaw), local[1] + oy + a * math.sin(yaw), local[2] + oz

    def fill(self, position: PositionNed, attitude: Attitude, row: np.ndarray) -> None:
        """Write the ``M_*`` row of ``position`` and ``attitude``."""
        roll, pitch, yaw = attitude.roll, attitude.pitch, attitude.yaw
        north, east, down = self.position(position.position, yaw)
        vn, ve, vd = position.velocity
        rates = euler_rates(roll, pitch, attitude.body_rates)
        c, s = math.cos(yaw), math.sin(yaw)
        if self.point_offset_m:
            vn -= self.point_offset_m * rates[2] * s
            ve += self.point_offset_m * rates[2] * c
        speed = vn * c + ve * s if self.is_rover else 0.0
        row[M_POS:M_SPEED + 1] = (north, east, down, vn, ve, vd, roll, pitch, yaw, *rates, speed)


def local_origin_geodetic(home: Home) -> tuple[float, float, float]:
    """(lat, lon, alt) of the local frame's origin, from HOME_POSITION (home and its local position)."""
    x, y, z = home.position
    lat, lon, alt = pymap3d.ned2geodetic(-x, -y, -z, home.latitude_deg, home.longitude_deg, home.altitude_msl_m)
    return float(lat), float(lon), float(alt)


def align_origins(homes: Mapping[str, Home], anchor: str, anchor_origin: Sequence[float]) -> dict[str, np.ndarray]:
    """Every vehicle's local origin in the mission frame, given where ``anchor``'s origin is.

    The other origins follow from the geodetic origins HOME_POSITION implies, relative to the
    anchor's (flat-earth NED at the anchor's origin).
    """
    lat0, lon0, alt0 = local_origin_geodetic(homes[anchor])
    base = np.asarray(anchor_origin, dtype=float)
    out = {}
    for name, home in homes.items():
        lat, lon, alt = local_origin_geodetic(home)
        out[name] = base + np.asarray(pymap3d.geodetic2ned(lat, lon, alt, lat0, lon0, alt0), dtype=float)
    return out
