"""Mode tables: encode/decode round trips and the role helpers."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link.modes import (
    UNKNOWN_MODE,
    UnsupportedVehicle,
    decode_mode,
    do_set_mode_params,
    encode_mode,
    hold_mode_for,
    land_mode_for,
    mode_names,
    offboard_mode_for,
)

PX4 = mavlink.MAV_AUTOPILOT_PX4
ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
QUAD = mavlink.MAV_TYPE_QUADROTOR
HEXA = mavlink.MAV_TYPE_HEXAROTOR
ROVER = mavlink.MAV_TYPE_GROUND_ROVER
BOAT = mavlink.MAV_TYPE_SURFACE_BOAT

VEHICLES = [
    pytest.param(PX4, QUAD, id="px4-quad"),
    pytest.param(ARDUPILOT, QUAD, id="arducopter"),
    pytest.param(ARDUPILOT, ROVER, id="ardurover"),
]


@pytest.mark.parametrize(("autopilot", "vehicle_type"), VEHICLES)
def test_every_mode_name_round_trips(autopilot: int, vehicle_type: int) -> None:
    names = mode_names(autopilot, vehicle_type)
    assert len(names) >= 10
    custom_modes = set()
    for name in names:
        base_mode, custom_mode = encode_mode(autopilot, vehicle_type, name)
        assert base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert decode_mode(autopilot, vehicle_type, base_mode | mavlink.MAV_MODE_FLAG_SAFETY_ARMED, custom_mode) == name
        custom_modes.add(custom_mode)
    assert len(custom_modes) == len(names)


@pytest.mark.parametrize(
    ("name", "main", "sub"),
    [
        ("MANUAL", 1, 0),
        ("POSCTL", 3, 0),
        ("OFFBOARD", 6, 0),
        ("AUTO.TAKEOFF", 4, 2),
        ("AUTO.LOITER", 4, 3),
        ("AUTO.RTL", 4, 5),
        ("AUTO.LAND", 4, 6),
    ],
)
def test_px4_custom_mode_layout(name: str, main: int, sub: int) -> None:
    assert encode_mode(PX4, QUAD, name) == (1, (main << 16) | (sub << 24))
    assert do_set_mode_params(PX4, QUAD, name) == (1.0, float(main), float(sub))


@pytest.mark.parametrize(
    ("vehicle_type", "name", "number"),
    [
        (QUAD, "STABILIZE", 0),
        (QUAD, "GUIDED", 4),
        (QUAD, "LOITER", 5),
        (QUAD, "RTL", 6),
        (QUAD, "LAND", 9),
        (QUAD, "BRAKE", 17),
        (QUAD, "GUIDED_NOGPS", 20),
        (ROVER, "MANUAL", 0),
        (ROVER, "HOLD", 4),
        (ROVER, "AUTO", 10),
        (ROVER, "RTL", 11),
        (ROVER, "GUIDED", 15),
    ],
)
def test_ardupilot_mode_numbers(vehicle_type: int, name: str, number: int) -> None:
    assert encode_mode(ARDUPILOT, vehicle_type, name) == (1, number)
    assert do_set_mode_params(ARDUPILOT, vehicle_type, name) == (1.0, float(number), 0.0)


def test_names_are_case_insensitive_on_encode() -> None:
    assert encode_mode(PX4, QUAD, "auto.loiter") == encode_mode(PX4, QUAD, "AUTO.LOITER")


def test_role_helpers() -> None:
    assert offboard_mode_for(PX4, QUAD, attitude_control=True) == "OFFBOARD"
    assert offboard_mode_for(PX4, ROVER, attitude_control=False) == "OFFBOARD"
    assert offboard_mode_for(ARDUPILOT, HEXA, attitude_control=True) == "GUIDED_NOGPS"
    assert offboard_mode_for(ARDUPILOT, QUAD, attitude_control=False) == "GUIDED"
    assert offboard_mode_for(ARDUPILOT, ROVER, attitude_control=True) == "GUIDED"
    assert hold_mode_for(PX4, QUAD) == "AUTO.LOITER"
    assert hold_mode_for(ARDUPILOT, QUAD) == "BRAKE"
    assert hold_mode_for(ARDUPILOT, BOAT) == "HOLD"
    assert land_mode_for(PX4, QUAD) == "AUTO.LAND"
    assert land_mode_for(PX4, ROVER) == "AUTO.LOITER"
    assert land_mode_for(ARDUPILOT, QUAD) == "LAND"
    assert land_mode_for(ARDUPILOT, ROVER) == "HOLD"
    assert "GUID_OPTIONS" in (offboard_mode_for.__doc__ or "")


def test_unknown_modes_and_vehicles() -> None:
    with pytest.raises(ValueError, match="unknown mode 'WARP'"):
        encode_mode(PX4, QUAD, "WARP")
    with pytest.raises(UnsupportedVehicle, match="MAV_TYPE_FIXED_WING"):
        encode_mode(ARDUPILOT, mavlink.MAV_TYPE_FIXED_WING, "GUIDED")
    with pytest.raises(UnsupportedVehicle, match="MAV_AUTOPILOT_GENERIC"):
        offboard_mode_for(mavlink.MAV_AUTOPILOT_GENERIC, QUAD, attitude_control=True)
    assert decode_mode(PX4, QUAD, 1, 0x7F << 16) == UNKNOWN_MODE
    assert decode_mode(PX4, QUAD, 0, 6 << 16) == UNKNOWN_MODE  # custom mode flag clear
    assert decode_mode(mavlink.MAV_AUTOPILOT_GENERIC, QUAD, 1, 0) == UNKNOWN_MODE
