"""Flight mode names <-> HEARTBEAT / MAV_CMD_DO_SET_MODE encodings, per autopilot and vehicle type.

Pure functions, no I/O.  Canonical names are PX4's (``"OFFBOARD"``,
``"POSCTL"``, ``"AUTO.LOITER"``...) and ArduPilot's (``"GUIDED"``,
``"GUIDED_NOGPS"``, ``"BRAKE"``, ``"HOLD"``...).

PX4 packs its mode into HEARTBEAT.custom_mode as main mode in bits 16-23 and
sub mode (used by AUTO) in bits 24-31; MAV_CMD_DO_SET_MODE takes them as
param2 and param3.  The mode numbers are pymavlink's (``mavutil``'s
``PX4_CUSTOM_MAIN_MODE_*`` / ``PX4_CUSTOM_SUB_MODE_AUTO_*``), the one copy of
PX4's table this project has (``sitl.modes`` uses it too).  ArduPilot's custom_mode is the mode number of the
firmware (Copter and Rover number their modes differently), sent as param2.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

from pymavlink import mavutil

from .dialect import enum_name, mavlink

__all__ = [
    "UNKNOWN_MODE",
    "UnsupportedVehicle",
    "decode_mode",
    "do_set_mode_params",
    "encode_mode",
    "hold_mode_for",
    "land_mode_for",
    "mode_names",
    "offboard_mode_for",
]

UNKNOWN_MODE = "UNKNOWN"

_PX4_MAIN_SHIFT = 16
_PX4_SUB_SHIFT = 24


def _px4_modes_from_pymavlink() -> dict[str, tuple[int, int]]:
    """PX4's ``(main mode, sub mode)`` pairs, named as PX4 names them, from pymavlink's copy of px4_custom_mode.h.

    ``PX4_CUSTOM_MAIN_MODE_<NAME>`` gives ``<NAME>`` (sub mode 0) and ``PX4_CUSTOM_SUB_MODE_AUTO_<NAME>``
    gives ``AUTO.<NAME>``; ordered by (main, sub).
    """
    constants = vars(mavutil)
    main_prefix, auto_prefix = "PX4_CUSTOM_MAIN_MODE_", "PX4_CUSTOM_SUB_MODE_AUTO_"
    auto = int(mavutil.PX4_CUSTOM_MAIN_MODE_AUTO)
    modes = {
        name.removeprefix(main_prefix): (int(value), 0)
        for name, value in constants.items()
        if name.startswith(main_prefix) and value != auto
    }
    modes.update(
        (f"AUTO.{name.removeprefix(auto_prefix)}", (auto, int(value)))
        for name, value in constants.items()
        if name.startswith(auto_prefix)
    )
    for name, main_sub in _PX4_MODES_MISSING_FROM_PYMAVLINK.items():
        modes.setdefault(name, main_sub)
    for name in _PX4_MODES_RETIRED:
        modes.pop(name, None)
    return dict(sorted(modes.items(), key=lambda item: item[1]))


# pymavlink (2.4.x) lacks PX4's precision-land sub mode; pymavlink's value wins once it has one.
_PX4_MODES_MISSING_FROM_PYMAVLINK: Mapping[str, tuple[int, int]] = {
    "AUTO.PRECLAND": (int(mavutil.PX4_CUSTOM_MAIN_MODE_AUTO), 9),
}
# Return-to-ground-station: removed from PX4 (its sub mode number is reserved), still in pymavlink.
_PX4_MODES_RETIRED = frozenset({"AUTO.RTGS"})

_PX4_MODES: Mapping[str, tuple[int, int]] = _px4_modes_from_pymavlink()

_MULTIROTOR_TYPES = frozenset(
    {
        mavlink.MAV_TYPE_QUADROTOR,
        mavlink.MAV_TYPE_COAXIAL,
        mavlink.MAV_TYPE_HELICOPTER,
        mavlink.MAV_TYPE_HEXAROTOR,
        mavlink.MAV_TYPE_OCTOROTOR,
        mavlink.MAV_TYPE_TRICOPTER,
        mavlink.MAV_TYPE_DODECAROTOR,
        mavlink.MAV_TYPE_DECAROTOR,
        mavlink.MAV_TYPE_GENERIC_MULTIROTOR,
    }
)
_GROUND_TYPES = frozenset({mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_TYPE_SURFACE_BOAT})


class UnsupportedVehicle(ValueError):
    """The autopilot / vehicle type combination has no mode table here."""


@dataclass(frozen=True)
class _ModeTable:
    """Modes of one firmware flavour and the roles the companion needs."""

    custom_modes: Mapping[str, int]
    offboard: str
    offboard_attitude: str
    hold: str
    land: str
    px4_layout: bool

    @cached_property
    def names_by_custom_mode(self) -> Mapping[int, str]:
        return {value: name for name, value in self.custom_modes.items()}

    def custom_mode(self, name: str) -> int:
        try:
            return self.custom_modes[name.upper()]
        except KeyError:
            raise ValueError(f"unknown mode {name!r}; known modes: {', '.join(self.custom_modes)}") from None


def _px4_custom_mode(main: int, sub: int) -> int:
    return (main << _PX4_MAIN_SHIFT) | (sub << _PX4_SUB_SHIFT)


def _ardupilot_modes(enum_name: str) -> dict[str, int]:
    """Mode numbers from the dialect's COPTER_MODE / ROVER_MODE enums."""
    prefix = f"{enum_name}_"
    return {
        entry.name.removeprefix(prefix): value
        for value, entry in mavlink.enums[enum_name].items()
        if not entry.name.endswith("_ENUM_END")
    }


_PX4_CUSTOM_MODES = {name: _px4_custom_mode(main, sub) for name, (main, sub) in _PX4_MODES.items()}
_PX4_AIR = _ModeTable(_PX4_CUSTOM_MODES, "OFFBOARD", "OFFBOARD", "AUTO.LOITER", "AUTO.LAND", px4_layout=True)
_PX4_GROUND = _ModeTable(_PX4_CUSTOM_MODES, "OFFBOARD", "OFFBOARD", "AUTO.LOITER", "AUTO.LOITER", px4_layout=True)
_ARDUCOPTER = _ModeTable(_ardupilot_modes("COPTER_MODE"), "GUIDED", "GUIDED_NOGPS", "BRAKE", "LAND", px4_layout=False)
_ARDUROVER = _ModeTable(_ardupilot_modes("ROVER_MODE"), "GUIDED", "GUIDED", "HOLD", "HOLD", px4_layout=False)


def _table(autopilot: int, vehicle_type: int) -> _ModeTable:
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return _PX4_GROUND if vehicle_type in _GROUND_TYPES else _PX4_AIR
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        if vehicle_type in _MULTIROTOR_TYPES:
            return _ARDUCOPTER
        if vehicle_type in _GROUND_TYPES:
            return _ARDUROVER
        raise UnsupportedVehicle(
            f"ArduPilot vehicle type {enum_name('MAV_TYPE', vehicle_type)} is not supported (Copter and Rover are)"
        )
    raise UnsupportedVehicle(
        f"autopilot {enum_name('MAV_AUTOPILOT', autopilot)} is not supported (PX4 and ArduPilot are)"
    )


def mode_names(autopilot: int, vehicle_type: int) -> tuple[str, ...]:
    """Every mode name known for this autopilot and vehicle type."""
    return tuple(_table(autopilot, vehicle_type).custom_modes)


def encode_mode(autopilot: int, vehicle_type: int, name: str) -> tuple[int, int]:
    """``(base_mode, custom_mode)`` as a HEARTBEAT of a vehicle in mode ``name`` carries them."""
    return mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, _table(autopilot, vehicle_type).custom_mode(name)


def decode_mode(autopilot: int, vehicle_type: int, base_mode: int, custom_mode: int) -> str:
    """Mode name of a HEARTBEAT; ``"UNKNOWN"`` for unmapped modes or vehicles (never raises)."""
    if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return UNKNOWN_MODE
    try:
        table = _table(autopilot, vehicle_type)
    except UnsupportedVehicle:
        return UNKNOWN_MODE
    return table.names_by_custom_mode.get(custom_mode, UNKNOWN_MODE)


def do_set_mode_params(autopilot: int, vehicle_type: int, name: str) -> tuple[float, float, float]:
    """param1-3 of the MAV_CMD_DO_SET_MODE that selects ``name``.

    param1 is MAV_MODE_FLAG_CUSTOM_MODE_ENABLED; PX4 takes main and sub mode
    as param2 and param3, ArduPilot its mode number as param2.
    """
    table = _table(autopilot, vehicle_type)
    base_mode = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    custom_mode = table.custom_mode(name)
    if table.px4_layout:
        main, sub = (custom_mode >> _PX4_MAIN_SHIFT) & 0xFF, (custom_mode >> _PX4_SUB_SHIFT) & 0xFF
        return base_mode, float(main), float(sub)
    return base_mode, float(custom_mode), 0.0


def offboard_mode_for(autopilot: int, vehicle_type: int, attitude_control: bool) -> str:
    """Mode in which the vehicle follows setpoints streamed by a companion computer.

    PX4: ``OFFBOARD`` for every kind of setpoint.

    ArduPilot Copter: ``GUIDED`` for position/velocity setpoints.  Attitude
    setpoints (SET_ATTITUDE_TARGET) are accepted in ``GUIDED_NOGPS`` (no
    position estimate needed) and in ``GUIDED``; this returns
    ``GUIDED_NOGPS`` when ``attitude_control`` is set.  By default ArduPilot
    reads SET_ATTITUDE_TARGET.thrust as a climb-rate demand (0.5 = hold
    altitude).  Setting bit 3 of the ``GUID_OPTIONS`` parameter
    ("SetAttitudeTarget interprets Thrust As Thrust") makes it a normalized
    collective thrust 0..1, which is what a thrust-producing attitude
    controller sends; set that parameter before streaming attitude setpoints.

    ArduPilot Rover: ``GUIDED``.
    """
    table = _table(autopilot, vehicle_type)
    return table.offboard_attitude if attitude_control else table.offboard


def hold_mode_for(autopilot: int, vehicle_type: int) -> str:
    """Mode that stops the vehicle and holds its position (PX4 ``AUTO.LOITER``, Copter ``BRAKE``, Rover ``HOLD``)."""
    return _table(autopilot, vehicle_type).hold


def land_mode_for(autopilot: int, vehicle_type: int) -> str:
    """Mode that lands an aircraft in place; ground vehicles get their hold mode."""
    return _table(autopilot, vehicle_type).land
