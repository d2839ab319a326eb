"""ArduPilot's parameters for what the companion and MAVProxy read, and the PX4 names the SITL's machinery reads.

ArduPilot sends every parameter as a float cast (an INT8/16/32 value as the float of the
integer), with its own type; PARAM_SET is read the same way (``ArduParamSpec.bytewise`` False).
Defaults are ArduPilot's (ArduCopter ``Parameters.cpp``, ``mode_guided.cpp``, ``AC_WPNav``,
``AP_Motors``, ``AP_Arming``, ``GCS_Common.cpp``; ArduRover ``Parameters.cpp``) but for
MOT_THST_HOVER and ANGLE_MAX, which come from the mission's airframe and limits as the PX4
personality's MPC_THR_HOVER / MPC_TILTMAX_AIR do.

The SITL's shared parts (navigator speeds, setpoint limits, auto-disarm, the PX4 failsafes) read
PX4 names; ``ArduParamTable`` answers them from the ArduPilot parameter they correspond to
(``PX4_ALIASES``: name, scale) or with a constant that switches the PX4 behaviour off
(``PX4_CONSTANTS``).  Only the ArduPilot names are visible on the wire.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from ..parameters import ParamSpec, ParamTable

_INT8 = mavlink.MAV_PARAM_TYPE_INT8
_INT16 = mavlink.MAV_PARAM_TYPE_INT16
_INT32 = mavlink.MAV_PARAM_TYPE_INT32
_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class ArduParamSpec(ParamSpec):
    """An ArduPilot parameter: its own wire type, values as a float cast."""

    wire: int = _REAL32

    bytewise = False

    @property
    def mav_type(self) -> int:
        return self.wire


def _i(name: str, default: float, lo: float, hi: float, wire: int, text: str) -> ArduParamSpec:
    return ArduParamSpec(name, "int", default, lo, hi, text, wire)


def _f(name: str, default: float, lo: float, hi: float, text: str) -> ArduParamSpec:
    return ArduParamSpec(name, "float", default, lo, hi, text, _REAL32)


_SIM = (
    _i("SIM_DIST_ON", 0, 0, 1, _INT8, "1: the paper's acceleration disturbance on the plant (the project's)"),
    _f("SIM_MASS", 0.65, 0.1, 10.0, "kg, true mass of the plant (the project's)"),
    _i("SIM_UNCERT_ON", 0, 0, 1, _INT8, "1: the paper's parametric uncertainty on the plant (the project's)"),
)
_COMMON = (
    _i("ARMING_CHECK", 1, 0, 0x7FFFFFFF, _INT32, "arming checks bitmask (1: all); not modelled, stored"),
    _i("FS_THR_ENABLE", 1, 0, 6, _INT8, "RC throttle failsafe; no RC here: stored, never triggers"),
    _f("FS_GCS_TIMEOUT", 5.0, 2.0, 120.0, "s, GCS heartbeat timeout of the GCS failsafe"),
    _i("SYSID_MYGCS", 255, 1, 255, _INT16, "system id whose HEARTBEATs the GCS failsafe watches"),
    _i("SYSID_THISMAV", 1, 1, 255, _INT16, "MAVLink system id (read at boot)"),
)
COPTER_PARAMS: tuple[ArduParamSpec, ...] = (*_COMMON, *_SIM,
    _i("ANGLE_MAX", 3000, 1000, 8000, _INT16, "cdeg, lean angle limit"),
    _i("DISARM_DELAY", 10, 0, 127, _INT8, "s, auto-disarm this long landed with the motors idle (0: never)"),
    _i("FS_GCS_ENABLE", 0, 0, 7, _INT8, "GCS failsafe: 0 off, 1/2/3/6 RTL, 4/5 land, 7 brake (landed: disarm)"),
    _i("GUID_OPTIONS", 0, 0, 0xFFFF, _INT32, "bit 3 (8): SET_ATTITUDE_TARGET thrust is thrust, not a climb rate"),
    _f("GUID_TIMEOUT", 3.0, 0.1, 5.0, "s, velocity/acceleration/attitude target timeout of GUIDED"),
    _i("LAND_ALT_LOW", 1000, 100, 10000, _INT16, "cm, below this LAND descends at LAND_SPEED"),
    _i("LAND_SPEED", 50, 30, 200, _INT16, "cm/s, final descent speed of LAND"),
    _i("LAND_SPEED_HIGH", 0, 0, 2500, _INT16, "cm/s, descent speed of LAND above LAND_ALT_LOW (0: WPNAV_SPEED_DN)"),
    _f("MOT_THST_HOVER", 0.35, 0.125, 0.6875, "normalised hover thrust"),
    _i("RTL_ALT", 1500, 200, 300000, _INT32, "cm, minimum altitude above home of RTL's return"),
    _f("WPNAV_SPEED", 1000.0, 20.0, 2000.0, "cm/s, horizontal speed of RTL and far position targets"),
    _f("WPNAV_SPEED_DN", 150.0, 10.0, 500.0, "cm/s, descent speed limit (GUIDED climb-rate range)"),
    _f("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, "cm/s, climb speed of takeoff and RTL (GUIDED climb-rate range)"),
)
ROVER_PARAMS: tuple[ArduParamSpec, ...] = (*_COMMON,
    _i("FS_GCS_ENABLE", 0, 0, 2, _INT8, "GCS failsafe: 0 off, 1 RTL (here: hold), 2 hold"),
    _f("GUID_TIMEOUT", 3.0, 0.1, 5.0, "s, GUIDED velocity / yaw-rate target timeout (Rover Parameters.cpp)"),
)

# PX4 name -> (ArduPilot name, scale): what the shared machinery reads.
PX4_ALIASES: dict[str, tuple[str, float]] = {
    "MAV_SYS_ID": ("SYSID_THISMAV", 1.0),
    "MPC_THR_HOVER": ("MOT_THST_HOVER", 1.0),
    "MPC_TILTMAX_AIR": ("ANGLE_MAX", 0.01),
    "MPC_TKO_SPEED": ("WPNAV_SPEED_UP", 0.01),
    "MPC_Z_V_AUTO_UP": ("WPNAV_SPEED_UP", 0.01),
    "MPC_Z_VEL_MAX_UP": ("WPNAV_SPEED_UP", 0.01),
    "MPC_Z_VEL_MAX_DN": ("WPNAV_SPEED_DN", 0.01),
    "MPC_LAND_SPEED": ("LAND_SPEED", 0.01),
    "MPC_XY_CRUISE": ("WPNAV_SPEED", 0.01),
    "RTL_RETURN_ALT": ("RTL_ALT", 0.01),
    "COM_DISARM_LAND": ("DISARM_DELAY", 1.0),
    "COM_DISARM_PRFLT": ("DISARM_DELAY", 1.0),
    "COM_OF_LOSS_T": ("GUID_TIMEOUT", 1.0),
    "COM_DL_LOSS_T": ("FS_GCS_TIMEOUT", 1.0),
}
# PX4 names with no ArduPilot counterpart here: the PX4 behaviour they drive stays off.
PX4_CONSTANTS: dict[str, float] = {
    "NAV_DLL_ACT": 0.0,  # PX4's data-link loss: off (the GCS failsafe is ArduPilot's, sitl.ardupilot.firmware)
    "COM_OBL_RC_ACT": 5.0,  # never used: the personality never enters PX4's OFFBOARD
    "GF_ACTION": 2.0, "GF_MAX_HOR_DIST": 0.0, "GF_MAX_VER_DIST": 0.0,  # ArduPilot's fence is not modelled
    "MPC_XY_VEL_MAX": 5.0,  # the position loop's far-target cap, as the PX4 personality's (faster: a limit cycle)
    "MIS_TAKEOFF_ALT": 2.5,  # only a mission's takeoff without altitude
    "MC_ROLLRATE_MAX": 220.0, "MC_PITCHRATE_MAX": 220.0, "MC_YAWRATE_MAX": 200.0,  # as the PX4 personality
}

# PX4-personality value -> ArduPilot value, for the server's table (sitl.server builds a PX4 one).
_FROM_PX4: dict[str, tuple[str, float]] = {
    "MAV_SYS_ID": ("SYSID_THISMAV", 1.0), "MPC_THR_HOVER": ("MOT_THST_HOVER", 1.0),
    "MPC_TILTMAX_AIR": ("ANGLE_MAX", 100.0), "SIM_MASS": ("SIM_MASS", 1.0), "SIM_UNCERT_ON": ("SIM_UNCERT_ON", 1.0),
    "SIM_DIST_ON": ("SIM_DIST_ON", 1.0),
}


class ArduParamTable(ParamTable):
    """ArduPilot's parameters; PX4 names read through ``PX4_ALIASES`` / ``PX4_CONSTANTS`` (not settable)."""

    def __getitem__(self, name: str) -> float:
        if self.index(name) is not None:
            return super().__getitem__(name)
        alias = PX4_ALIASES.get(name)
        if alias is not None and self.index(alias[0]) is not None:
            return super().__getitem__(alias[0]) * alias[1]
        return PX4_CONSTANTS[name]

    @classmethod
    def from_px4(cls, px4: ParamTable, is_quad: bool, overrides: Mapping[str, float] | None = None) -> ArduParamTable:
        """The ArduPilot table of a vehicle the server configured with PX4 names, then ``overrides``."""
        specs = COPTER_PARAMS if is_quad else ROVER_PARAMS
        table = cls(specs)
        for px4_name, (name, scale) in _FROM_PX4.items():
            if px4.index(px4_name) is not None and table.index(name) is not None:
                value = px4[px4_name] * scale
                spec = table.spec(table.index(name) or 0)
                value = min(max(value, spec.minimum), spec.maximum)
                table.set(name, float(round(value)) if spec.type == "int" else value)
        for name, value in (overrides or {}).items():
            if not table.set(name, value):
                raise ValueError(f"{name}: {value} is not a valid value")
        return table


def guid_thrust_as_thrust(params: ParamTable) -> bool:
    """GUID_OPTIONS bit 3, "SetAttitudeTarget_ThrustAsThrust"."""
    return bool(int(params["GUID_OPTIONS"]) & (1 << 3))


def guided_timeout_s(params: ParamTable) -> float:
    """ModeGuided::get_timeout_ms: GUID_TIMEOUT, at least 0.1 s."""
    return max(params["GUID_TIMEOUT"], 0.1)


def land_speed(params: ParamTable, height_m: float) -> float:
    """ModeLand's descent speed [m/s] at ``height_m`` above home: LAND_SPEED below LAND_ALT_LOW, else the high one."""
    if height_m <= params["LAND_ALT_LOW"] * 0.01:
        return params["LAND_SPEED"] * 0.01
    high = params["LAND_SPEED_HIGH"]
    return (high if high > 0 else params["WPNAV_SPEED_DN"]) * 0.01


def climb_speeds(params: ParamTable) -> tuple[float, float]:
    """(up, down) [m/s]: WPNAV_SPEED_UP, WPNAV_SPEED_DN."""
    return params["WPNAV_SPEED_UP"] * 0.01, params["WPNAV_SPEED_DN"] * 0.01

