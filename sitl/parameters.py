"""The parameters of an emulated vehicle: PX4 names, types, ranges, and PX4's wire encoding.

PX4 sends every parameter in PARAM_VALUE's float field: REAL32 as the float, INT32 *bytewise*
(the four bytes of the int reinterpreted as a float), which MAVSDK's param plugin and MAVProxy
decode for a PX4 autopilot.  PARAM_SET is decoded the same way; an INT32 parameter also takes a
REAL32 carrying an integral value (C-cast encoding).  A value outside the range is refused: the
answer is a PARAM_VALUE with the old value.  Parameters are indexed in name order, as PX4 does.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Literal

from pymavlink.dialects.v20 import common as mavlink

ParamType = Literal["float", "int"]


@dataclass(frozen=True)
class ParamSpec:
    name: str
    type: ParamType
    default: float
    minimum: float
    maximum: float
    description: str

    bytewise = True  # INT32 travels bytewise (PX4); False: as a float cast (ArduPilot, sitl.ardupilot.params)

    def __post_init__(self) -> None:
        if len(self.name) > 16:
            raise ValueError(f"parameter name {self.name!r} is longer than 16 characters")
        if not self.minimum <= self.default <= self.maximum:
            raise ValueError(f"{self.name}: default {self.default} outside [{self.minimum}, {self.maximum}]")

    @property
    def mav_type(self) -> int:
        return mavlink.MAV_PARAM_TYPE_INT32 if self.type == "int" else mavlink.MAV_PARAM_TYPE_REAL32

    def accepts(self, value: float) -> bool:
        if not math.isfinite(value) or not self.minimum <= value <= self.maximum:
            return False
        return self.type == "float" or value == int(value)


def _int_bits_as_float(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", value))[0]


def _float_bits_as_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def encode_wire(spec: ParamSpec, value: float) -> float:
    """PARAM_VALUE.param_value for ``value`` of ``spec`` (INT32 bytewise, or cast for ``bytewise`` False)."""
    return _int_bits_as_float(int(value)) if spec.type == "int" and spec.bytewise else float(value)


def decode_wire(spec: ParamSpec, wire_value: float, wire_type: int) -> float | None:
    """The value a PARAM_SET carries for ``spec``, or None when it cannot be one (type mismatch)."""
    if not spec.bytewise:  # ArduPilot: every type as a float cast
        return float(wire_value)
    if wire_type == mavlink.MAV_PARAM_TYPE_INT32:
        if spec.type != "int":
            return None
        return float(_float_bits_as_int(wire_value))
    if wire_type == mavlink.MAV_PARAM_TYPE_REAL32:
        return float(wire_value)
    return None


# The failsafe actions of COM_OBL_RC_ACT and NAV_DLL_ACT are mapped to modes in sitl.supervision.
# Every PX4-named default is PX4's (commander_params.c, mc_pos_control's *.yaml, navigator's and
# geofence's params, v1.15) but MPC_XY_VEL_MAX (5, PX4 12); the deviations (that one, MPC_THR_HOVER
# and MPC_TILTMAX_AIR from the airframe, some ranges) are listed with their reasons in docs/sitl.md.
# SIM_* are the SITL's own.
QUAD_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("COM_DISARM_LAND", "float", 2.0, -1.0, 20.0, "s, auto-disarm this long after landing (<= 0: never)"),
    ParamSpec("COM_DISARM_PRFLT", "float", 10.0, -1.0, 60.0, "s, auto-disarm if not taking off (<= 0: never)"),
    ParamSpec("COM_DL_LOSS_T", "int", 10, 5, 300, "s, GCS heartbeat timeout of the data-link-loss failsafe"),
    ParamSpec("COM_OBL_RC_ACT", "int", 0, 0, 7, "offboard loss: 0-2 hold (no RC), 3 RTL, 4 land, 5 hold, 6-7 disarm"),
    ParamSpec("COM_OF_LOSS_T", "float", 1.0, 0.0, 60.0, "s, setpoint timeout that ends OFFBOARD"),
    ParamSpec("GF_ACTION", "int", 2, 0, 5, "geofence action: 0 none, 1 warn, 2 hold, 3 RTL, 4 terminate, 5 land"),
    ParamSpec("GF_MAX_HOR_DIST", "float", 0.0, 0.0, 10000.0, "m, geofence: horizontal distance from home (0: off)"),
    ParamSpec("GF_MAX_VER_DIST", "float", 0.0, 0.0, 10000.0, "m, geofence: altitude above home (0: off)"),
    ParamSpec("MAV_SYS_ID", "int", 1, 1, 250, "MAVLink system id (read at boot)"),
    ParamSpec("MC_PITCHRATE_MAX", "float", 220.0, 0.0, 1800.0, "deg/s, pitch rate limit of the rate controller"),
    ParamSpec("MC_ROLLRATE_MAX", "float", 220.0, 0.0, 1800.0, "deg/s, roll rate limit of the rate controller"),
    ParamSpec("MC_YAWRATE_MAX", "float", 200.0, 0.0, 1800.0, "deg/s, yaw rate limit of the rate controller"),
    ParamSpec("MIS_TAKEOFF_ALT", "float", 2.5, 0.0, 80.0, "m, takeoff altitude above home"),
    ParamSpec("MPC_LAND_SPEED", "float", 0.7, 0.2, 2.0, "m/s, descent speed of LAND"),
    ParamSpec("MPC_THR_HOVER", "float", 0.5, 0.1, 0.8, "normalised hover thrust of the position loop"),
    ParamSpec("MPC_TILTMAX_AIR", "float", 45.0, 20.0, 89.0, "deg, tilt limit of the position loop"),
    ParamSpec("MPC_TKO_SPEED", "float", 1.5, 1.0, 5.0, "m/s, climb speed of TAKEOFF"),
    ParamSpec("MPC_XY_CRUISE", "float", 5.0, 1.0, 20.0, "m/s, horizontal speed of RTL"),
    ParamSpec("MPC_XY_VEL_MAX", "float", 5.0, 1.0, 20.0, "m/s, horizontal speed limit, far-target approach (PX4: 12)"),
    ParamSpec("MPC_Z_VEL_MAX_DN", "float", 1.5, 0.5, 4.0, "m/s, descent speed limit of the position loop"),
    ParamSpec("MPC_Z_VEL_MAX_UP", "float", 3.0, 0.5, 8.0, "m/s, climb speed limit of the position loop"),
    ParamSpec("MPC_Z_V_AUTO_UP", "float", 3.0, 0.5, 8.0, "m/s, climb speed of RTL"),
    ParamSpec("NAV_DLL_ACT", "int", 0, 0, 6, "data-link-loss action: 0 off, 1 hold, 2 RTL, 3 land, 5-6 disarm"),
    ParamSpec("RTL_RETURN_ALT", "float", 60.0, 0.0, 150.0, "m, minimum altitude above home of RTL's return leg"),
    ParamSpec("SIM_DIST_ON", "int", 0, 0, 1, "1: the paper's acceleration disturbance on the plant"),
    ParamSpec("SIM_MASS", "float", 0.65, 0.1, 10.0, "kg, true mass of the plant (the loops keep the nominal)"),
    ParamSpec("SIM_UNCERT_ON", "int", 0, 0, 1, "1: the paper's parametric uncertainty on the plant"),
)
ROVER_PARAMS: tuple[ParamSpec, ...] = tuple(
    spec for spec in QUAD_PARAMS
    if spec.name in {"COM_DL_LOSS_T", "COM_OBL_RC_ACT", "COM_OF_LOSS_T", "MAV_SYS_ID", "NAV_DLL_ACT"}
)


class ParamTable:
    """Current values of one vehicle's parameters, in index (name) order."""

    def __init__(self, specs: Iterable[ParamSpec], defaults: Mapping[str, float] | None = None) -> None:
        self.specs: tuple[ParamSpec, ...] = tuple(sorted(specs, key=lambda s: s.name))
        self._index = {spec.name: i for i, spec in enumerate(self.specs)}
        self._values = [spec.default for spec in self.specs]
        for name, value in (defaults or {}).items():
            if not self.set(name, value):
                raise ValueError(f"{name}: default {value} is not a valid value")

    def __len__(self) -> int:
        return len(self.specs)

    def __getitem__(self, name: str) -> float:
        return self._values[self._index[name]]

    def index(self, name: str) -> int | None:
        return self._index.get(name)

    def spec(self, index: int) -> ParamSpec:
        return self.specs[index]

    def value(self, index: int) -> float:
        return self._values[index]

    def set(self, name: str, value: float) -> bool:
        """Set ``name`` if ``value`` is in range (and integral for an int); False leaves it unchanged."""
        index = self._index.get(name)
        if index is None or not self.specs[index].accepts(value):
            return False
        self._values[index] = float(value)
        return True
