"""ArduCopter and ArduRover flight modes: their numbers (pymavlink's tables), flags and what the SITL does in each.

HEARTBEAT.custom_mode is the mode number (``mavutil.mode_mapping_acm`` / ``mode_mapping_rover``,
the same tables MAVProxy uses for ``mode GUIDED``); DO_SET_MODE (and SET_MODE) carries it as
param2 with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in param1.  Each emulated mode is carried out by
one of the SITL's behaviours (``Behaviour``); a mode number outside these is refused.
"""

from __future__ import annotations

from enum import Enum

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

COPTER_MODES: dict[str, int] = {name: number for number, name in mavutil.mode_mapping_acm.items()}
ROVER_MODES: dict[str, int] = {name: number for number, name in mavutil.mode_mapping_rover.items()}


class Behaviour(Enum):
    """What the SITL flies in a mode."""

    GUIDED = "guided"  # position / velocity / attitude targets (copter), velocity + yaw rate (rover)
    GUIDED_NOGPS = "guided_nogps"  # attitude targets only; level at zero climb rate without them
    LEVEL = "level"  # level attitude, zero climb rate (ALT_HOLD; STABILIZE with centred sticks, no RC)
    HOLD = "hold"  # hold position (LOITER, POSHOLD, BRAKE); the rover stops
    LAND = "land"
    RTL = "rtl"
    AUTO = "auto"  # the uploaded mission (sitl.mission_runner)


# ArduCopter: the modes this SITL emulates.  STABILIZE is the boot mode (as ArduCopter's default).
COPTER_BEHAVIOUR: dict[int, Behaviour] = {
    COPTER_MODES["STABILIZE"]: Behaviour.LEVEL,
    COPTER_MODES["ALT_HOLD"]: Behaviour.LEVEL,
    COPTER_MODES["AUTO"]: Behaviour.AUTO,
    COPTER_MODES["GUIDED"]: Behaviour.GUIDED,
    COPTER_MODES["LOITER"]: Behaviour.HOLD,
    COPTER_MODES["RTL"]: Behaviour.RTL,
    COPTER_MODES["LAND"]: Behaviour.LAND,
    COPTER_MODES["POSHOLD"]: Behaviour.HOLD,
    COPTER_MODES["BRAKE"]: Behaviour.HOLD,
    COPTER_MODES["GUIDED_NOGPS"]: Behaviour.GUIDED_NOGPS,
}
# ArduRover: MANUAL is the boot mode (INITIAL_MODE 0); without RC the manual modes stop the rover.
ROVER_BEHAVIOUR: dict[int, Behaviour] = {
    ROVER_MODES["MANUAL"]: Behaviour.HOLD,
    ROVER_MODES["ACRO"]: Behaviour.HOLD,
    ROVER_MODES["STEERING"]: Behaviour.HOLD,
    ROVER_MODES["HOLD"]: Behaviour.HOLD,
    ROVER_MODES["LOITER"]: Behaviour.HOLD,
    ROVER_MODES["GUIDED"]: Behaviour.GUIDED,
}

COPTER_BOOT_MODE = COPTER_MODES["STABILIZE"]
ROVER_BOOT_MODE = ROVER_MODES["MANUAL"]

# ArduCopter's Mode::allows_arming (mode.h): false in LAND, RTL, BRAKE (and AUTO without AUTO_OPTIONS' arming bit).
COPTER_NOT_ARMABLE = frozenset(COPTER_MODES[n] for n in ("LAND", "RTL", "BRAKE", "AUTO"))
# GCS_MAVLINK_Copter::base_mode: GUIDED_ENABLED in the modes that navigate.
_COPTER_GUIDED_FLAG = frozenset(COPTER_MODES[n] for n in ("AUTO", "RTL", "LOITER", "GUIDED", "POSHOLD", "BRAKE"))
_ROVER_MANUAL = frozenset(ROVER_MODES[n] for n in ("MANUAL", "ACRO", "STEERING"))
_ROVER_GUIDED_FLAG = frozenset(ROVER_MODES[n] for n in ("AUTO", "GUIDED", "RTL", "SMART_RTL", "LOITER"))


def mode_table(is_quad: bool) -> dict[int, Behaviour]:
    return COPTER_BEHAVIOUR if is_quad else ROVER_BEHAVIOUR


def mode_name(is_quad: bool, number: int) -> str:
    names = mavutil.mode_mapping_acm if is_quad else mavutil.mode_mapping_rover
    return str(names.get(number, f"Mode({number})"))


def base_mode(is_quad: bool, number: int, armed: bool) -> int:
    """HEARTBEAT.base_mode as ArduCopter / ArduRover set it."""
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if is_quad:
        flags |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED  # "all modes ... have some form of manual override"
        if number in _COPTER_GUIDED_FLAG:
            flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    else:
        if number in _ROVER_MANUAL:
            flags |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if number in _ROVER_GUIDED_FLAG:
            flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    if armed:
        flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    return flags
