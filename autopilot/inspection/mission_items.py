"""A vehicle's flyable mission as MAVLink mission items, for PX4 or ArduPilot.

A quad's mission is ``NAV_TAKEOFF`` (straight up over its start to the first waypoint's height),
``DO_CHANGE_SPEED`` (the planned cruise speed), its ``NAV_WAYPOINT`` s and then
``NAV_RETURN_TO_LAUNCH`` (``end="rtl"``, the default) or ``NAV_LAND`` at the last waypoint
(``end="land"``).  A rover's has no takeoff and ends with ``NAV_RETURN_TO_LAUNCH`` or, for
``end="land"``, with nothing: it stops and holds at its last waypoint (PX4 and ArduRover hold at the
end of a mission).  Positions are lat, lon (deg) and altitude relative to home (frame 3,
``MAV_FRAME_GLOBAL_RELATIVE_ALT``); commands without a position use frame 2 (``MAV_FRAME_MISSION``)
as QGroundControl writes them.  Home is never an item here: the ``.plan`` carries it as
``plannedHomePosition`` and the WPL file as its row 0 (autopilot.inspection.mission_files).

Firmware differences (PX4: ``mission/mission_block.cpp``; ArduPilot: ``AP_Mission`` and the
Copter/Rover mission-command pages): PX4 reads ``NAV_WAYPOINT`` / ``NAV_TAKEOFF`` / ``NAV_LAND``
param 4 as the yaw to hold, so it gets each leg's heading; ArduPilot's ``AP_Mission`` keeps only
param 1 (hold time) of a Copter/Rover ``NAV_WAYPOINT`` (yaw follows ``WP_YAW_BEHAVIOR``), so it
gets 0.  Acceptance radius, hold time and pass radius are 0: each firmware's own defaults
(``NAV_ACC_RAD``, ``WPNAV_RADIUS``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Firmware = Literal["px4", "ardupilot"]
MissionEnd = Literal["rtl", "land"]
FIRMWARES: tuple[Firmware, ...] = ("px4", "ardupilot")
MISSION_ENDS: tuple[MissionEnd, ...] = ("rtl", "land")

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
SPEED_TYPE_GROUND = 1  # DO_CHANGE_SPEED param 1
THROTTLE_NO_CHANGE = -1.0  # DO_CHANGE_SPEED param 3
MAV_AUTOPILOT = {"px4": 12, "ardupilot": 3}  # MAV_AUTOPILOT_PX4, MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_TYPE_QUADROTOR = 2
MAV_TYPE_GROUND_ROVER = 10


@dataclass(frozen=True)
class MissionItem:
    """One mission item: command, frame and its seven parameters (p1-p4, lat, lon, alt)."""

    command: int
    frame: int
    params: tuple[float, ...]  # seven

    @property
    def position(self) -> tuple[float, float, float]:
        return self.params[4], self.params[5], self.params[6]


def _item(command: int, frame: int, *params: float) -> MissionItem:
    assert len(params) == 7
    return MissionItem(command, frame, tuple(float(v) for v in params))


def vehicle_items(
    points: np.ndarray,
    yaw_deg: np.ndarray,
    home_latlon: tuple[float, float],
    quad: bool,
    speed_mps: float,
    firmware: Firmware,
    end: MissionEnd,
) -> list[MissionItem]:
    """The mission of one vehicle (see the module docstring).

    ``points`` (n, 3): lat, lon (deg), altitude relative to home (m) of its waypoints; ``yaw_deg``
    the heading of the leg each one starts; ``home_latlon`` its start on the ground.
    """

    def yaw(k: int) -> float:
        return float(yaw_deg[k]) % 360.0 if firmware == "px4" else 0.0

    items = []
    if quad:
        items.append(
            _item(MAV_CMD_NAV_TAKEOFF, MAV_FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, yaw(0), *home_latlon, points[0, 2])
        )
    items.append(
        _item(MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, SPEED_TYPE_GROUND, speed_mps, THROTTLE_NO_CHANGE, 0, 0, 0, 0)
    )
    items += [
        _item(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, yaw(k), lat, lon, alt)
        for k, (lat, lon, alt) in enumerate(points)
    ]
    if end == "rtl":
        items.append(_item(MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_FRAME_MISSION, 0, 0, 0, 0, 0, 0, 0))
    elif quad:  # land where the last waypoint is, on the ground (altitude 0 above the flat home)
        items.append(
            _item(
                MAV_CMD_NAV_LAND,
                MAV_FRAME_GLOBAL_RELATIVE_ALT,
                0,
                0,
                0,
                yaw(len(points) - 1),
                points[-1, 0],
                points[-1, 1],
                0.0,
            )
        )
    return items
