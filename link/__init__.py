"""MAVLink over asyncio, on pymavlink framing.

Transport-level connections (UDP in/out, TCP, serial) shared by several
vehicles, per-vehicle telemetry/commands/setpoint streams, flight mode
tables for PX4 and ArduPilot, and .tlog recording.  Independent of any
control code.
"""

from .commands import CommandPolicy
from .connection import COMPANION, QGC, Connection, Identity, Subscription, open_connection
from .dialect import LandedState, MAVLinkMessage, MavResult, mavlink
from .errors import CommandFailed, CommandTimeout, ConnectionClosed, LinkError, LinkTimeout
from .modes import (
    UnsupportedVehicle,
    decode_mode,
    do_set_mode_params,
    encode_mode,
    hold_mode_for,
    land_mode_for,
    mode_names,
    offboard_mode_for,
)
from .setpoints import AttitudeStream, PositionStream, SetpointStream, VelocityFrame, VelocityStream
from .stats import ComponentStats, ConnectionStats
from .telemetry import (
    Attitude,
    Battery,
    ExtendedState,
    GlobalPosition,
    Gps,
    Heartbeat,
    Home,
    PositionNed,
    Sample,
    SysStatus,
)
from .tlog import TlogRecorder
from .urls import parse_url
from .vehicle import Vehicle, VehicleStats, wait_vehicle

__all__ = [
    "COMPANION",
    "QGC",
    "Attitude",
    "AttitudeStream",
    "Battery",
    "CommandFailed",
    "CommandPolicy",
    "CommandTimeout",
    "ComponentStats",
    "Connection",
    "ConnectionClosed",
    "ConnectionStats",
    "ExtendedState",
    "GlobalPosition",
    "Gps",
    "Heartbeat",
    "Home",
    "Identity",
    "LandedState",
    "LinkError",
    "LinkTimeout",
    "MAVLinkMessage",
    "MavResult",
    "PositionNed",
    "PositionStream",
    "Sample",
    "SetpointStream",
    "Subscription",
    "SysStatus",
    "TlogRecorder",
    "UnsupportedVehicle",
    "Vehicle",
    "VehicleStats",
    "VelocityFrame",
    "VelocityStream",
    "decode_mode",
    "do_set_mode_params",
    "encode_mode",
    "hold_mode_for",
    "land_mode_for",
    "mavlink",
    "mode_names",
    "offboard_mode_for",
    "open_connection",
    "parse_url",
    "wait_vehicle",
]
