"""Mission items as the SITL stores them, and which ones it accepts (PX4's parse_mavlink_mission_item).

An item is kept as MISSION_ITEM_INT carries it: a global item's latitude/longitude in degE7 with
frame GLOBAL_INT or GLOBAL_RELATIVE_ALT_INT (a legacy MISSION_ITEM's float degrees converted,
GLOBAL/GLOBAL_RELATIVE_ALT mapped to those), a MAV_FRAME_MISSION item's x/y as given.  It is
sent back in the form it was asked for (MISSION_ITEM_INT or legacy MISSION_ITEM), so a download
returns what was uploaded.

Accepted, per plan type, as PX4 accepts them (and the SITL acts on them):

- mission, global frames: NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF;
  MAV_FRAME_MISSION: DO_CHANGE_SPEED, NAV_RETURN_TO_LAUNCH, NAV_DELAY;
- fence: NAV_FENCE_POLYGON_VERTEX_INCLUSION/_EXCLUSION (param1 vertex count >= 3),
  NAV_FENCE_CIRCLE_INCLUSION/_EXCLUSION (param1 radius), NAV_FENCE_RETURN_POINT;
- rally: NAV_RALLY_POINT.

A frame other than GLOBAL(_INT), GLOBAL_RELATIVE_ALT(_INT) and MISSION -> MAV_MISSION_UNSUPPORTED_FRAME;
another command -> MAV_MISSION_UNSUPPORTED; a fence or rally command in a mission, or a polygon
of fewer than 3 vertices -> MAV_MISSION_ERROR (as PX4); a fence/rally plan with a mission
command -> MAV_MISSION_UNSUPPORTED.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

# PX4's storage sizes (dataman): mission items, fence points, safe points.
MAX_COUNT = {
    mavlink.MAV_MISSION_TYPE_MISSION: 500,
    mavlink.MAV_MISSION_TYPE_FENCE: 64,
    mavlink.MAV_MISSION_TYPE_RALLY: 8,
}

GLOBAL_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL: mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
}
_FLOAT_FRAME = {
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
}

POLYGON_COMMANDS = {
    mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
}
CIRCLE_COMMANDS = {mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
FENCE_COMMANDS = POLYGON_COMMANDS | CIRCLE_COMMANDS | {mavlink.MAV_CMD_NAV_FENCE_RETURN_POINT}
RALLY_COMMANDS = {mavlink.MAV_CMD_NAV_RALLY_POINT}

MISSION_GLOBAL_COMMANDS = {
    mavlink.MAV_CMD_NAV_WAYPOINT,
    mavlink.MAV_CMD_NAV_LOITER_UNLIM,
    mavlink.MAV_CMD_NAV_LOITER_TIME,
    mavlink.MAV_CMD_NAV_LAND,
    mavlink.MAV_CMD_NAV_TAKEOFF,
}
MISSION_FRAME_COMMANDS = {
    mavlink.MAV_CMD_DO_CHANGE_SPEED,
    mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    mavlink.MAV_CMD_NAV_DELAY,
}


@dataclass(frozen=True)
class MissionItem:
    frame: int  # GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT or MISSION
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int  # degE7 in the global frames
    y: int
    z: float

    @property
    def is_global(self) -> bool:
        return self.frame in _FLOAT_FRAME

    @property
    def relative_alt(self) -> bool:
        return self.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT

    @property
    def lat_lon(self) -> tuple[float, float]:
        return self.x * 1e-7, self.y * 1e-7

    def message(
        self, to: tuple[int, int], seq: int, current: int, mission_type: int, int_mode: bool
    ) -> mavlink.MAVLink_message:
        """MISSION_ITEM_INT (or, in the legacy float mode, MISSION_ITEM) of this item."""
        p1, p2, p3, p4 = self.params
        if int_mode:
            return mavlink.MAVLink_mission_item_int_message(
                to[0],
                to[1],
                seq,
                self.frame,
                self.command,
                current,
                self.autocontinue,
                p1,
                p2,
                p3,
                p4,
                self.x,
                self.y,
                self.z,
                mission_type,
            )
        frame = _FLOAT_FRAME.get(self.frame, self.frame)
        x, y = (self.x * 1e-7, self.y * 1e-7) if self.is_global else (float(self.x), float(self.y))
        return mavlink.MAVLink_mission_item_message(
            to[0],
            to[1],
            seq,
            frame,
            self.command,
            current,
            self.autocontinue,
            p1,
            p2,
            p3,
            p4,
            x,
            y,
            self.z,
            mission_type,
        )


def item_from_message(msg: Any, int_mode: bool) -> MissionItem:
    """The stored form of a MISSION_ITEM_INT (``int_mode``) or a legacy MISSION_ITEM."""
    params = (msg.param1, msg.param2, msg.param3, msg.param4)
    frame = GLOBAL_FRAMES.get(msg.frame, msg.frame)
    if int_mode:
        x, y = int(msg.x), int(msg.y)
    elif frame in _FLOAT_FRAME:
        x, y = round(msg.x * 1e7), round(msg.y * 1e7)
    else:
        x, y = round(msg.x), round(msg.y)
    return MissionItem(frame, msg.command, msg.autocontinue, params, x, y, msg.z)


def check_item(item: MissionItem, mission_type: int) -> int:
    """MAV_MISSION_ACCEPTED, or the MAV_MISSION_RESULT that refuses ``item`` in a plan of ``mission_type``."""
    if not item.is_global and item.frame != mavlink.MAV_FRAME_MISSION:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    cmd = item.command
    if mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
        if cmd in FENCE_COMMANDS or cmd in RALLY_COMMANDS:
            return mavlink.MAV_MISSION_ERROR  # PX4's check against a client mixing plan types
        allowed = MISSION_GLOBAL_COMMANDS if item.is_global else MISSION_FRAME_COMMANDS
        return mavlink.MAV_MISSION_ACCEPTED if cmd in allowed else mavlink.MAV_MISSION_UNSUPPORTED
    allowed = FENCE_COMMANDS if mission_type == mavlink.MAV_MISSION_TYPE_FENCE else RALLY_COMMANDS
    if not item.is_global or cmd not in allowed:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if cmd in POLYGON_COMMANDS and round(item.params[0]) < 3:
        return mavlink.MAV_MISSION_ERROR  # PX4: "Fence: too few vertices"
    if cmd in CIRCLE_COMMANDS and not item.params[0] > 0.0:
        return mavlink.MAV_MISSION_INVALID_PARAM1
    return mavlink.MAV_MISSION_ACCEPTED
