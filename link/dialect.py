"""MAVLink 2 dialect and protocol enums shared by the whole ``link`` package.

The ArduPilot dialect is a superset of ``common.xml``, so it decodes PX4 and
ArduPilot traffic alike.  It is imported from ``pymavlink.dialects.v20``
directly, which forces MAVLink 2 framing without touching ``MAVLINK20`` in
the process environment.
"""

from __future__ import annotations

import logging
from enum import IntEnum

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = [
    "LandedState",
    "MAVLinkMessage",
    "MavResult",
    "Quaternion",
    "Vector3",
    "command_name",
    "enum_name",
    "mavlink",
    "message_id",
]

_log = logging.getLogger(__name__)

MAVLinkMessage = mavlink.MAVLink_message
"""Base class of every decoded or encodable MAVLink message."""

Quaternion = tuple[float, float, float, float]
"""Attitude quaternion as MAVLink carries it: Hamilton, ``(w, x, y, z)``, rotating body FRD to NED."""

Vector3 = tuple[float, float, float]


class MavResult(IntEnum):
    """``MAV_RESULT``: outcome reported by a COMMAND_ACK."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8
    COMMAND_UNSUPPORTED_MAV_FRAME = 9

    @classmethod
    def from_wire(cls, value: int) -> MavResult:
        """Convert a received result code; codes unknown to this version map to FAILED."""
        try:
            return cls(value)
        except ValueError:
            _log.warning("unknown MAV_RESULT %d treated as FAILED", value)
            return cls.FAILED


class LandedState(IntEnum):
    """``MAV_LANDED_STATE`` from EXTENDED_SYS_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


def message_id(message: int | str) -> int:
    """Numeric id of a message given by id or by name (``"ATTITUDE"``)."""
    if isinstance(message, int):
        return message
    try:
        return int(getattr(mavlink, f"MAVLINK_MSG_ID_{message.upper()}"))
    except AttributeError:
        raise ValueError(f"unknown MAVLink message name {message!r}") from None


def enum_name(enum: str, value: int) -> str:
    """Name of ``value`` in the dialect enum ``enum`` (``"MAV_TYPE"``), or the number itself."""
    entry = mavlink.enums[enum].get(value)
    return entry.name if entry is not None else str(value)


def command_name(command: int) -> str:
    """Readable ``MAV_CMD_*`` name with its number, e.g. ``MAV_CMD_NAV_LAND (21)``."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return f"{entry.name} ({command})" if entry is not None else f"MAV_CMD {command}"
