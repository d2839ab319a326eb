"""PX4 flight modes as HEARTBEAT.custom_mode and MAV_CMD_DO_SET_MODE encode them.

custom_mode = main mode << 16 | sub mode << 24; DO_SET_MODE carries main and sub mode in param2
and param3 with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED in param1.
"""

from __future__ import annotations

from enum import Enum

from pymavlink.dialects.v20 import common as mavlink

_MAIN_SHIFT = 16
_SUB_SHIFT = 24


class Mode(Enum):
    """(main mode, sub mode) of PX4's commander."""

    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    AUTO_READY = (4, 1)
    AUTO_TAKEOFF = (4, 2)
    AUTO_LOITER = (4, 3)
    AUTO_MISSION = (4, 4)
    AUTO_RTL = (4, 5)
    AUTO_LAND = (4, 6)
    ACRO = (5, 0)
    OFFBOARD = (6, 0)
    STABILIZED = (7, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << _MAIN_SHIFT) | (sub << _SUB_SHIFT)

    @property
    def label(self) -> str:
        """PX4's name, e.g. ``AUTO.LOITER``."""
        return self.name.replace("_", ".", 1) if self.name.startswith("AUTO_") else self.name

    @property
    def base_mode_flags(self) -> int:
        """HEARTBEAT.base_mode bits of this mode besides CUSTOM_MODE_ENABLED and SAFETY_ARMED."""
        if self.value[0] in (4, 6):
            return (mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
                    | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED)
        if self is Mode.MANUAL or self is Mode.ACRO:
            return mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        return mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> Mode | None:
        """The mode of DO_SET_MODE's (param2, param3); None for a pair PX4 does not have."""
        try:
            return cls((main, sub))
        except ValueError:
            return None


# Modes that need an RC or a mission, neither of which this SITL has: switching to them is refused.
UNAVAILABLE_MODES = frozenset({Mode.MANUAL, Mode.ALTCTL, Mode.POSCTL, Mode.ACRO, Mode.STABILIZED, Mode.AUTO_MISSION,
                               Mode.AUTO_READY})
