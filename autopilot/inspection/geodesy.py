"""The mission's local NED frame about a geodetic origin (WGS84, via pymap3d).

North and east are pymap3d's NED of the point at the origin's altitude; down is the altitude
difference to the origin (flat ground: a vehicle 10 m above the ground anywhere is at down -10),
which is how the simulator models the park.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

from .schema import GeodeticOrigin


@dataclass(frozen=True)
class LocalFrame:
    origin: GeodeticOrigin

    def to_ned(self, lat_deg, lon_deg, alt_m=None) -> np.ndarray:
        """(n, 3) NED metres of geodetic points; without ``alt_m`` they lie on the ground."""
        o = self.origin
        lat = np.atleast_1d(np.asarray(lat_deg, dtype=float))
        lon = np.atleast_1d(np.asarray(lon_deg, dtype=float))
        n, e, _ = pymap3d.geodetic2ned(lat, lon, np.full_like(lat, o.alt_m), o.lat_deg, o.lon_deg, o.alt_m)
        down = np.zeros_like(lat) if alt_m is None else o.alt_m - np.atleast_1d(np.asarray(alt_m, dtype=float))
        return np.column_stack([n, e, down])

    def to_geodetic(self, ned) -> np.ndarray:
        """(n, 3) latitude, longitude (degrees) and altitude (m, origin datum) of NED points."""
        o = self.origin
        p = np.atleast_2d(np.asarray(ned, dtype=float))
        lat, lon, _ = pymap3d.ned2geodetic(p[:, 0], p[:, 1], np.zeros(len(p)), o.lat_deg, o.lon_deg, o.alt_m)
        return np.column_stack([lat, lon, o.alt_m - p[:, 2]])

    def latlon_to_ne(self, latlon) -> np.ndarray:
        """(n, 2) north, east of [lat, lon] pairs."""
        ll = np.asarray(latlon, dtype=float).reshape(-1, 2)
        return self.to_ned(ll[:, 0], ll[:, 1])[:, :2]
