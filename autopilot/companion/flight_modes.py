"""Which flight modes the phases use, chosen from the vehicle's HEARTBEAT (link.modes tables).

============  ============  ======================  ===============
role          PX4           ArduPilot Copter        ArduPilot Rover
============  ============  ======================  ===============
offboard      OFFBOARD      GUIDED_NOGPS            GUIDED
hold          AUTO.LOITER   BRAKE                   HOLD
land          AUTO.LAND     LAND                    HOLD
============  ============  ======================  ===============

Quadrotors get attitude + thrust setpoints (SET_ATTITUDE_TARGET), which ArduPilot Copter flies in
GUIDED_NOGPS.  ArduPilot reads SET_ATTITUDE_TARGET.thrust as a climb-rate demand unless bit 3 of
GUID_OPTIONS ("SetAttitudeTarget interprets Thrust As Thrust") is set; with it, thrust is the
normalised collective thrust the controller computes.  ``check_thrust_semantics`` refuses to fly
an ArduPilot copter without that bit.  Rovers get body-frame velocity + yaw-rate setpoints.
"""

from __future__ import annotations

from dataclasses import dataclass

from link import Heartbeat, Vehicle, hold_mode_for, land_mode_for, mavlink, offboard_mode_for

from .errors import FlightError
from .vehicle_params import read_param

GUID_OPTIONS_THRUST_AS_THRUST = 1 << 3

@dataclass(frozen=True)
class FlightModes:
    offboard: str
    hold: str
    land: str  # ground vehicles: their hold mode


def flight_modes(heartbeat: Heartbeat, is_quad: bool) -> FlightModes:
    """The modes of a vehicle that sent ``heartbeat`` (link.UnsupportedVehicle for other autopilots)."""
    autopilot, vehicle_type = heartbeat.autopilot, heartbeat.vehicle_type
    return FlightModes(offboard=offboard_mode_for(autopilot, vehicle_type, attitude_control=is_quad),
                       hold=hold_mode_for(autopilot, vehicle_type), land=land_mode_for(autopilot, vehicle_type))


async def check_thrust_semantics(name: str, vehicle: Vehicle, is_quad: bool) -> None:
    """ArduPilot copters must read attitude-target thrust as thrust (GUID_OPTIONS bit 3)."""
    heartbeat = vehicle.heartbeat
    if not is_quad or heartbeat is None or heartbeat.autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return
    value, _ = await read_param(vehicle, "GUID_OPTIONS")
    if not int(value) & GUID_OPTIONS_THRUST_AS_THRUST:
        raise FlightError(f"{name}: ArduPilot GUID_OPTIONS is {int(value)}: set bit 3 (add 8, "
                              "'SetAttitudeTarget interprets Thrust As Thrust') so thrust setpoints are thrust")
