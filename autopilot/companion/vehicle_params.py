"""Autopilot parameters over MAVLink: their wire encoding and reading one (PARAM_REQUEST_READ).

PX4 carries INT32 parameters bytewise in PARAM_VALUE's / PARAM_SET's float field (the int's bytes
reinterpreted), ArduPilot as a float cast.  ``read_param`` re-sends its request until a
PARAM_VALUE with the name arrives (``attempts`` x ``timeout_s``).
"""

from __future__ import annotations

import struct

from link import LinkTimeout, MAVLinkMessage, Vehicle, mavlink

PARAM_TIMEOUT_S = 1.0
PARAM_ATTEMPTS = 4


def _bytewise(vehicle: Vehicle, param_type: int) -> bool:
    heartbeat = vehicle.heartbeat
    return (heartbeat is not None and heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4
            and param_type in (mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32))


def decode_param(vehicle: Vehicle, message: MAVLinkMessage) -> float:
    """The value of a PARAM_VALUE from ``vehicle``."""
    if _bytewise(vehicle, message.param_type):
        return float(struct.unpack("<i", struct.pack("<f", message.param_value))[0])
    return float(message.param_value)


def encode_param(vehicle: Vehicle, value: float, param_type: int) -> float:
    """PARAM_SET.param_value carrying ``value`` of ``param_type`` to ``vehicle``."""
    if _bytewise(vehicle, param_type):
        return struct.unpack("<f", struct.pack("<i", round(value)))[0]
    return float(value)


async def read_param(vehicle: Vehicle, name: str, *, timeout_s: float = PARAM_TIMEOUT_S,
                     attempts: int = PARAM_ATTEMPTS) -> tuple[float, int]:
    """(value, MAV_PARAM_TYPE) of parameter ``name``; ``LinkTimeout`` if it never answers."""
    request = mavlink.MAVLink_param_request_read_message(vehicle.system_id, vehicle.component_id, name.encode(), -1)
    for _ in range(attempts):
        vehicle.connection.send(request, target=vehicle.source)
        try:  # subscribes before the event loop runs again, so the answer cannot be missed
            message = await vehicle.connection.wait_message(
                "PARAM_VALUE", system_id=vehicle.system_id, component_id=vehicle.component_id, timeout=timeout_s,
                predicate=lambda m: m.param_id.rstrip("\0") == name)
        except LinkTimeout:
            continue
        return decode_param(vehicle, message), message.param_type
    raise LinkTimeout(vehicle.name, f"PARAM_VALUE {name}", timeout_s * attempts)
