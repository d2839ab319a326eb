"""PX4 custom modes: link.modes and sitl.modes (both built on pymavlink's table) against an independent copy.

The table below is written out by hand from PX4's src/modules/commander/px4_custom_mode.h on purpose: it
shares no code with pymavlink or this project, so a wrong or renumbered entry in either shows up here.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from link.modes import decode_mode, do_set_mode_params, encode_mode, mode_names
from sitl.modes import UNAVAILABLE_MODES, Mode

# PX4 name: (PX4_CUSTOM_MAIN_MODE_*, PX4_CUSTOM_SUB_MODE_AUTO_*)
PX4_CUSTOM_MODE_H = {
    "MANUAL": (1, 0),
    "ALTCTL": (2, 0),
    "POSCTL": (3, 0),
    "AUTO.READY": (4, 1),
    "AUTO.TAKEOFF": (4, 2),
    "AUTO.LOITER": (4, 3),
    "AUTO.MISSION": (4, 4),
    "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6),
    "AUTO.FOLLOW_TARGET": (4, 8),
    "AUTO.PRECLAND": (4, 9),
    "ACRO": (5, 0),
    "OFFBOARD": (6, 0),
    "STABILIZED": (7, 0),
    "RATTITUDE": (8, 0),
}

PX4 = mavlink.MAV_AUTOPILOT_PX4
VEHICLES = [
    pytest.param(mavlink.MAV_TYPE_QUADROTOR, id="quad"),
    pytest.param(mavlink.MAV_TYPE_HEXAROTOR, id="hexa"),
    pytest.param(mavlink.MAV_TYPE_GROUND_ROVER, id="rover"),
]


def custom_mode(main: int, sub: int) -> int:
    """HEARTBEAT.custom_mode of PX4: main mode in bits 16-23, sub mode in bits 24-31."""
    return main << 16 | sub << 24


@pytest.mark.parametrize("vehicle_type", VEHICLES)
@pytest.mark.parametrize(("name", "main_sub"), PX4_CUSTOM_MODE_H.items())
def test_link_encodes_and_decodes_px4_modes(vehicle_type: int, name: str, main_sub: tuple[int, int]) -> None:
    main, sub = main_sub
    assert encode_mode(PX4, vehicle_type, name) == (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode(main, sub))
    assert do_set_mode_params(PX4, vehicle_type, name) == (1.0, float(main), float(sub))
    armed = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert decode_mode(PX4, vehicle_type, armed, custom_mode(main, sub)) == name


@pytest.mark.parametrize("vehicle_type", VEHICLES)
def test_link_knows_every_px4_mode_and_only_consistent_extras(vehicle_type: int) -> None:
    names = mode_names(PX4, vehicle_type)
    assert set(PX4_CUSTOM_MODE_H) <= set(names)
    assert "AUTO.RTGS" not in names  # retired by PX4, still listed by pymavlink
    for extra in set(names) - set(PX4_CUSTOM_MODE_H):  # added by a newer pymavlink: must still round-trip
        _, encoded = encode_mode(PX4, vehicle_type, extra)
        assert decode_mode(PX4, vehicle_type, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, encoded) == extra
        assert encoded & 0xFFFF == 0


@pytest.mark.parametrize("mode", list(Mode), ids=lambda mode: mode.name)
def test_sitl_modes_match_px4(mode: Mode) -> None:
    main, sub = PX4_CUSTOM_MODE_H[mode.label]
    assert mode.value == (main, sub)
    assert mode.custom_mode == custom_mode(main, sub)
    assert Mode.from_main_sub(main, sub) is mode
    assert encode_mode(PX4, mavlink.MAV_TYPE_QUADROTOR, mode.label)[1] == mode.custom_mode  # link agrees


def test_sitl_mode_subset_and_unknown_pairs() -> None:
    assert {mode.label for mode in Mode} == {
        "MANUAL", "ALTCTL", "POSCTL", "AUTO.READY", "AUTO.TAKEOFF", "AUTO.LOITER", "AUTO.MISSION", "AUTO.RTL",
        "AUTO.LAND", "ACRO", "OFFBOARD", "STABILIZED",
    }  # fmt: skip
    assert Mode.from_main_sub(4, 9) is None  # PRECLAND: PX4 has it, this SITL does not
    assert Mode.from_main_sub(0, 0) is None
    assert Mode.OFFBOARD not in UNAVAILABLE_MODES and Mode.AUTO_LOITER not in UNAVAILABLE_MODES


def test_sitl_heartbeat_base_mode_flags() -> None:
    flag = mavlink
    auto = flag.MAV_MODE_FLAG_AUTO_ENABLED | flag.MAV_MODE_FLAG_GUIDED_ENABLED | flag.MAV_MODE_FLAG_STABILIZE_ENABLED
    assert Mode.OFFBOARD.base_mode_flags == auto
    assert Mode.AUTO_LAND.base_mode_flags == auto
    assert Mode.ACRO.base_mode_flags == mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    assert Mode.POSCTL.base_mode_flags == (
        mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    )
