"""Mission files of one vehicle: a QGroundControl ``.plan`` and a ``QGC WPL 110`` waypoint file.

``.plan``: QGroundControl's "Plan File Format" (fileType ``Plan``, version 1; ``mission`` version 2
with ``firmwareType`` 12 for PX4 or 3 for ArduPilot, ``vehicleType``, ``cruiseSpeed``,
``hoverSpeed``, ``plannedHomePosition`` and ``SimpleItem`` items; ``geoFence`` version 2;
``rallyPoints`` version 2).  Home is not an item: QGroundControl keeps it in
``plannedHomePosition`` and, for ArduPilot only, sends it as mission item 0 on upload (its
ArduPilot firmware plugin's ``sendHomePositionToVehicle()`` is true, PX4's false).  Items with a
position carry ``Altitude`` / ``AltitudeMode`` 1 (relative) / ``AMSLAltAboveTerrain`` as QGC
writes them; items without (return, change speed) only the MAVLink fields.

WPL 110: written by pymavlink's ``mavwp.MAVWPLoader.save`` (tab-separated ``seq current frame
command p1 p2 p3 p4 lat lon alt autocontinue``); row 0 is home (frame 0, altitude AMSL, current 1)
as ArduPilot, MAVProxy and Mission Planner keep it, row 1 the first item.  ``mavwp`` prints
numbers with ``%f``: positions are rounded to 1e-6 deg (at most 5.6 cm) and altitudes to 1e-6 m.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pymavlink import mavutil, mavwp

from .mission_items import MAV_AUTOPILOT, MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, Firmware, MissionItem

ALTITUDE_MODE_RELATIVE = 1  # QGroundControl's QGroundControlQmlGlobal::AltitudeModeRelative


def _plan_item(item: MissionItem, jump_id: int) -> dict:
    doc: dict = {
        "type": "SimpleItem",
        "command": item.command,
        "frame": item.frame,
        "params": list(item.params),
        "autoContinue": True,
        "doJumpId": jump_id,
    }
    if item.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT:
        doc.update({"Altitude": item.params[6], "AltitudeMode": ALTITUDE_MODE_RELATIVE, "AMSLAltAboveTerrain": None})
    return doc


def plan_document(
    items: list[MissionItem],
    home: tuple[float, float, float],
    firmware: Firmware,
    vehicle_type: int,
    cruise_mps: float,
    fence_latlon: np.ndarray,
) -> dict:
    """A QGroundControl plan of ``items``; ``home`` lat, lon, AMSL altitude; ``fence_latlon`` (k, 2)."""
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "mavformation",
        "mission": {
            "version": 2,
            "firmwareType": MAV_AUTOPILOT[firmware],
            "vehicleType": vehicle_type,
            "cruiseSpeed": cruise_mps,
            "hoverSpeed": cruise_mps,
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "items": [_plan_item(item, k + 1) for k, item in enumerate(items)],
            "plannedHomePosition": [float(home[0]), float(home[1]), float(home[2])],
        },
        "geoFence": {
            "version": 2,
            "circles": [],
            "polygons": [{"version": 1, "inclusion": True, "polygon": [[float(a), float(b)] for a, b in fence_latlon]}],
        },
        "rallyPoints": {"version": 2, "points": []},
    }


def _mission_item(seq: int, frame: int, command: int, current: int, params) -> mavutil.mavlink.MAVLink_message:
    p1, p2, p3, p4, x, y, z = (float(v) for v in params)
    return mavutil.mavlink.MAVLink_mission_item_message(0, 0, seq, frame, command, current, 1, p1, p2, p3, p4, x, y, z)


def write_wpl(path: Path, items: list[MissionItem], home: tuple[float, float, float]) -> None:
    """``path`` as a WPL 110 file: home (row 0), then ``items``."""
    loader = mavwp.MAVWPLoader()
    loader.add(_mission_item(0, MAV_FRAME_GLOBAL, mavutil.mavlink.MAV_CMD_NAV_WAYPOINT, 1, (0, 0, 0, 0, *home)))
    for k, item in enumerate(items, start=1):
        loader.add(_mission_item(k, item.frame, item.command, 0, item.params))
    loader.save(str(path))
