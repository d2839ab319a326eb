"""PX4's geofence (GF_MAX_HOR_DIST, GF_MAX_VER_DIST, GF_ACTION) and the SITL's hard bounds.

Checked once per tick (``Supervisor.check``) while a quadrotor is armed and in the air:

- **Fence**: when GF_MAX_HOR_DIST / GF_MAX_VER_DIST (> 0) is exceeded by the vehicle's position
  *predicted* at its stopping point (PX4's GF_PREDICT: the current velocity braked at
  ``BRAKE_ACCEL``), GF_ACTION is taken once per breach (PX4's default 2, hold).  The breach ends
  when the vehicle is back inside.
- **Fence plan** (uploaded with the mission protocol, mission type FENCE): inclusion and
  exclusion polygons (NAV_FENCE_POLYGON_VERTEX_*, param1 vertices in a row) and circles
  (NAV_FENCE_CIRCLE_*, param1 radius).  The predicted stopping point breaches when it is outside
  every inclusion zone (if there is one) or inside an exclusion zone; GF_ACTION as above.
- **Hard bounds** (always, whatever the parameters): with the predicted stopping point above
  ``HARD_CEILING_M`` over home or farther than ``HARD_RADIUS_M`` from it, OFFBOARD is ended with
  a hold, on every tick the vehicle is outside, so an offboard stream cannot fly it away unnoticed.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

from .fence_zones import FenceZones
from .modes import Mode

if TYPE_CHECKING:
    from .firmware import Firmware

HARD_CEILING_M = 1000.0
HARD_RADIUS_M = 10_000.0
BRAKE_ACCEL = 0.5 * 9.81  # m/s^2, braking assumed by the breach prediction

# GF_ACTION -> mode (None: warning only): 0 none, 1 warning, 2 hold, 3 RTL, 4 terminate, 5 land
_ACTIONS: dict[int, Mode | None] = {1: None, 2: Mode.AUTO_LOITER, 3: Mode.AUTO_RTL, 5: Mode.AUTO_LAND}
GF_TERMINATE = 4


def _stopping_offset(v: float) -> float:
    return v * abs(v) / (2.0 * BRAKE_ACCEL)


class Geofence:
    """The geofence of one ``Firmware``: ``check`` once per tick."""

    def __init__(self, firmware: Firmware) -> None:
        self._fw = firmware
        self.breached = False
        self.breaches = 0  # fence breaches acted on
        self.hard_stops = 0  # ticks a hard bound ended OFFBOARD
        self.zones = FenceZones(firmware)  # the uploaded fence plan

    def check(self) -> None:
        fw = self._fw
        if not (fw.is_quad and fw.armed and not fw.landed):
            self.breached = False
            return
        k = fw.model.kinematics()
        home = fw.home
        up = home[2] - k.position[2]
        horizontal = math.hypot(k.position[0] - home[0], k.position[1] - home[1])
        up_stop = max(up, up + _stopping_offset(-k.velocity[2]))
        px = k.position[0] + _stopping_offset(k.velocity[0])
        py = k.position[1] + _stopping_offset(k.velocity[1])
        horizontal_stop = max(horizontal, math.hypot(px - home[0], py - home[1]))
        if fw.mode is Mode.OFFBOARD and (up_stop > HARD_CEILING_M or horizontal_stop > HARD_RADIUS_M):
            self.hard_stops += 1
            fw.say(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: SITL hard bound exceeded, hold")
            fw.enter_mode(Mode.AUTO_LOITER)
        max_h, max_v = fw.params["GF_MAX_HOR_DIST"], fw.params["GF_MAX_VER_DIST"]
        outside = (max_h > 0.0 and horizontal_stop > max_h) or (max_v > 0.0 and up_stop > max_v)
        outside = outside or self.zones.breached((k.position[0], k.position[1]), (px, py))
        if outside and not self.breached:
            self._act(int(fw.params["GF_ACTION"]))
        self.breached = outside

    def _act(self, action: int) -> None:
        fw = self._fw
        if action == 0:
            return
        self.breaches += 1
        fw.say(mavlink.MAV_SEVERITY_CRITICAL, "Geofence breached")
        if action == GF_TERMINATE:
            fw.disarm("geofence: flight termination")
            return
        mode = _ACTIONS.get(action)
        if mode is not None:
            fw.enter_mode(mode)
