"""`formation fly MISSION --preflight`: connect to every vehicle and check it, without arming.

The checklist, per vehicle: identity (HEARTBEAT, autopilot, vehicle type, system id, bound),
modes (the offboard/guided mode exists), parameters (PARAM_REQUEST_READ), estimator, home,
battery, link (message rates, TIMESYNC round trip); then the start geometry of the formation
(origins aligned as the flight does, approach paths checked for separation: paths.py).
Nothing here arms, switches modes or sends setpoints.  ``run_preflight`` returns the ``Item``s.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from autopilot.control.formation import REF_POS
from autopilot.control.loop import M_POS
from autopilot.mission import start_positions
from link import LinkError, LinkTimeout, MAVLinkMessage, UnsupportedVehicle, Vehicle, mavlink

from .craft import Craft
from .errors import FlightError
from .flight_modes import GUID_OPTIONS_THRUST_AS_THRUST, flight_modes
from .paths import PathError, approach_plan, check_separation, rest_state, start_slots
from .runner import Companion
from .vehicle_params import read_param

RATE_WINDOW_S = 1.0  # message rates are counted over this much companion time
RATE_MARGIN = 0.8  # a stream must reach this share of the loop rate
MAX_RTT_S = 0.05
MIN_BATTERY_PCT = 50
HOVER_TOLERANCE = 0.1  # |MPC_THR_HOVER - the mission's hover thrust|
START_TOLERANCE_M = 1.0  # the leader within this of the mission start, north and east
SLOT_TOLERANCE_M = 3.0  # every follower within this of its start slot, north and east
HEALTH_SENSORS = (("gyro", mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO), ("accel", mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL),
                  ("ahrs", mavlink.MAV_SYS_STATUS_AHRS))
QUAD_TYPES = {mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_TYPE_HEXAROTOR, mavlink.MAV_TYPE_OCTOROTOR}
ROVER_TYPES = {mavlink.MAV_TYPE_GROUND_ROVER}
AUTOPILOTS = {mavlink.MAV_AUTOPILOT_PX4: "PX4", mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot"}


@dataclass(frozen=True)
class Item:
    vehicle: str  # "" for the formation
    name: str
    ok: bool
    detail: str
    fix: str = ""


def _item(vehicle: str, name: str, ok: bool, detail: str, fix: str) -> Item:
    return Item(vehicle, name, ok, detail, "" if ok else fix)


# --- identity, modes --------------------------------------------------------------------------------

def identity_items(craft: Craft) -> list[Item]:
    vehicle, name = craft.link, craft.name
    heartbeat = vehicle.heartbeat
    assert heartbeat is not None
    autopilot = AUTOPILOTS.get(heartbeat.autopilot)
    expected = QUAD_TYPES if craft.is_quad else ROVER_TYPES
    wanted = craft.target.system_id
    return [
        _item(name, "heartbeat", True, f"bound to {vehicle.system_id}/{vehicle.component_id} (two HEARTBEATs)", ""),
        _item(name, "autopilot", autopilot is not None, autopilot or f"autopilot {heartbeat.autopilot}",
              "fly PX4 or ArduPilot"),
        _item(name, "vehicle type", heartbeat.vehicle_type in expected,
              f"MAV_TYPE {heartbeat.vehicle_type} ({'quad' if craft.is_quad else 'rover'} expected)",
              "connect the mission's vehicle, or fix its [[vehicles]] type"),
        _item(name, "system id", wanted is None or vehicle.system_id == wanted,
              f"{vehicle.system_id}" + ("" if wanted is None else f" (#{wanted} expected)"),
              "set the autopilot's MAV_SYS_ID (PX4) / SYSID_THISMAV (ArduPilot) or the URL's #SYSID"),
    ]


def mode_item(craft: Craft) -> Item:
    heartbeat = craft.link.heartbeat
    assert heartbeat is not None
    try:
        modes = flight_modes(heartbeat, craft.is_quad)
    except UnsupportedVehicle as exc:
        return _item(craft.name, "modes", False, str(exc), "fly a PX4 or ArduPilot copter/rover")
    return _item(craft.name, "modes", True, f"offboard {modes.offboard}, hold {modes.hold}, land {modes.land}", "")


# --- parameters -----------------------------------------------------------------------------------

Rule = tuple[str, Callable[[float], bool], str, str]  # name, ok, what it should be, fix


def px4_rules(hover: float, is_quad: bool) -> list[Rule]:
    rules: list[Rule] = [
        ("COM_OF_LOSS_T", lambda v: 0.0 < v <= 1.0, "> 0 and <= 1 s", "param set COM_OF_LOSS_T 0.5"),
        ("COM_OBL_RC_ACT", lambda v: int(v) in (0, 1, 2, 3, 4, 5), "a hold/land/RTL action (not disarm)",
         "param set COM_OBL_RC_ACT 5"),
        ("NAV_DLL_ACT", lambda v: int(v) in (0, 1, 2, 3), "not a disarm (5, 6)", "param set NAV_DLL_ACT 2"),
    ]
    if is_quad:
        rules.append(("MPC_THR_HOVER", lambda v: abs(v - hover) <= HOVER_TOLERANCE,
                      f"within {HOVER_TOLERANCE:g} of the mission's hover thrust {hover:.3f}",
                      "fix [airframe] (m g / (4 T_max)) or param set MPC_THR_HOVER"))
    return rules


def ardupilot_rules(is_quad: bool) -> list[Rule]:
    if not is_quad:
        return [("FS_GCS_ENABLE", lambda v: True, "any (GCS failsafe)", "")]
    return [
        ("GUID_OPTIONS", lambda v: bool(int(v) & GUID_OPTIONS_THRUST_AS_THRUST), "bit 3 set (thrust as thrust)",
         "param set GUID_OPTIONS <value + 8>"),
        ("GUID_TIMEOUT", lambda v: 0.0 < v <= 3.0, "> 0 and <= 3 s", "param set GUID_TIMEOUT 1"),
        ("FS_GCS_ENABLE", lambda v: int(v) != 0, "a GCS failsafe enabled", "param set FS_GCS_ENABLE 1"),
    ]


def mygcs_item(name: str, fs_gcs_enable: float, mygcs: float | None, companion_sysid: int) -> Item | None:
    """ArduPilot's GCS failsafe watches HEARTBEATs of system SYSID_MYGCS only: with FS_GCS_ENABLE on,
    that must be the companion (None: SYSID_MYGCS did not answer).  No item when the failsafe is off."""
    if int(fs_gcs_enable) == 0:
        return None
    fix = f"param set SYSID_MYGCS {companion_sysid}"
    if mygcs is None:
        return _item(name, "SYSID_MYGCS", False, "no PARAM_VALUE answer", fix)
    return _item(name, "SYSID_MYGCS", int(mygcs) == companion_sysid,
                 f"{mygcs:g} (should be the companion's system id {companion_sysid}: "
                 f"FS_GCS_ENABLE is {fs_gcs_enable:g})", fix)


async def param_items(craft: Craft, hover: float, companion_sysid: int) -> list[Item]:
    vehicle = craft.link
    heartbeat = vehicle.heartbeat
    assert heartbeat is not None
    px4 = heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4
    rules = px4_rules(hover, craft.is_quad) if px4 else ardupilot_rules(craft.is_quad)
    items = [await _param_item(craft.name, vehicle, rule) for rule in rules]
    if not px4:
        items += await _mygcs_items(craft.name, vehicle, companion_sysid)
    return items


async def _mygcs_items(name: str, vehicle: Vehicle, companion_sysid: int) -> list[Item]:
    try:
        enable, _ = await read_param(vehicle, "FS_GCS_ENABLE")
    except LinkTimeout:
        return []  # reported by its own rule
    mygcs: float | None
    try:
        mygcs, _ = await read_param(vehicle, "SYSID_MYGCS")
    except LinkTimeout:
        mygcs = None
    item = mygcs_item(name, enable, mygcs, companion_sysid)
    return [] if item is None else [item]


async def _param_item(name: str, vehicle: Vehicle, rule: Rule) -> Item:
    param, ok, should, fix = rule
    try:
        value, _ = await read_param(vehicle, param)
    except LinkTimeout:
        return _item(name, param, False, "no PARAM_VALUE answer", "check the link and the parameter's name")
    return _item(name, param, ok(value), f"{value:g} (should be {should})", fix)


# --- estimator, home, battery, link ------------------------------------------------------------------

def health_items(craft: Craft, now: float, need_home: bool) -> list[Item]:
    vehicle, name = craft.link, craft.name
    status = vehicle.sys_status
    position = vehicle.position_ned
    bad = [] if status is None else [s for s, bit in HEALTH_SENSORS
                                     if status.sensors_present & bit and not status.sensors_health & bit]
    items = [
        _item(name, "estimator", status is not None and not bad,
              "no SYS_STATUS" if status is None else ("sensors healthy" if not bad else f"unhealthy: {', '.join(bad)}"),
              "wait for the estimator to converge; check the sensors (QGroundControl)"),
        _item(name, "local position", position is not None and now - position.received_at < 0.5,
              "LOCAL_POSITION_NED streaming" if position is not None else "no LOCAL_POSITION_NED",
              "a position estimate is needed (GPS/RTK or motion capture)"),
        _item(name, "home", vehicle.home is not None or not need_home,
              "HOME_POSITION received" if vehicle.home is not None else "no HOME_POSITION",
              "wait for a GPS fix / set home (MAV_CMD_DO_SET_HOME)"),
    ]
    items.append(_battery_item(craft))
    return items


def _battery_item(craft: Craft) -> Item:
    status = craft.link.sys_status
    remaining = None if status is None else status.battery_remaining_pct
    voltage = None if status is None else status.voltage_v
    if remaining is None:
        return _item(craft.name, "battery", status is not None, f"voltage {voltage} V, remaining not reported",
                     "no SYS_STATUS: check the link")
    volts = "—" if voltage is None else f"{voltage:.2f}"
    return _item(craft.name, "battery", remaining >= MIN_BATTERY_PCT,
                 f"{remaining} % ({volts} V), >= {MIN_BATTERY_PCT} % needed",
                 "charge or swap the battery")


def link_items(craft: Craft, counts: dict[str, int], window_s: float, rate_hz: float) -> list[Item]:
    items = []
    for message in ("LOCAL_POSITION_NED", "ATTITUDE"):
        rate = counts.get(message, 0) / window_s
        items.append(_item(craft.name, f"rate {message}", rate >= RATE_MARGIN * rate_hz,
                           f"{rate:.0f} Hz (loop {rate_hz:g} Hz)",
                           "raise MAV_x_RATE / SRx_* or the link's baud rate (>= 921600)"))
    rtt = craft.link.round_trip_s
    items.append(_item(craft.name, "round trip", rtt is not None and rtt <= MAX_RTT_S,
                       "no TIMESYNC answer" if rtt is None else f"{rtt * 1e3:.1f} ms (<= {MAX_RTT_S * 1e3:g} ms)",
                       "a faster link (Ethernet/UDP), or fewer hops"))
    return items


# --- start geometry --------------------------------------------------------------------------------

def geometry_items(companion: Companion) -> list[Item]:
    crafts = companion.crafts
    leader = crafts[0]
    start = start_positions(companion.mission)[leader.name][0]
    at = companion.meas[leader.index, M_POS:M_POS + 2]
    off = math.hypot(float(at[0] - start[0]), float(at[1] - start[1]))
    items = [_item(leader.name, "at start", off <= START_TOLERANCE_M,
                   f"{off:.2f} m from the mission start (<= {START_TOLERANCE_M:g} m)",
                   f"place {leader.name} below the mission start ({start[0]:g}, {start[1]:g}) N/E")]
    items += slot_items(companion)
    starts = np.stack([rest_state(row) for row in companion.meas])
    try:
        tables, duration = approach_plan(companion.loop, starts, companion.mission.fly.approach_speed_mps,
                                         companion.mission.safety.max_approach_s)
        check_separation(tables, [c.name for c in crafts], companion.loop.dt)
    except PathError as exc:
        return [*items, _item("", "approach", False, str(exc), "place the vehicles nearer their slots")]
    return [*items, _item("", "approach", True, f"{duration:.1f} s, paths separated", "")]


def slot_items(companion: Companion) -> list[Item]:
    """Followers near their start slots (horizontally: a grounded quad climbs to its slot)."""
    slots = start_slots(companion.loop)
    items = []
    for craft in companion.crafts:
        if int(companion.loop.leader[craft.index]) < 0:
            continue
        d = companion.meas[craft.index, M_POS:M_POS + 2] - slots[craft.index, REF_POS:REF_POS + 2]
        off = math.hypot(float(d[0]), float(d[1]))
        items.append(_item(craft.name, "near slot", off <= SLOT_TOLERANCE_M,
                           f"{off:.2f} m from its start slot (<= {SLOT_TOLERANCE_M:g} m)",
                           f"place {craft.name} below its slot (its offset from its leader)"))
    return items


# --- the run ---------------------------------------------------------------------------------------

async def _count(craft: Craft, companion: Companion) -> dict[str, int]:
    counts: dict[str, int] = {}

    def on_message(message: MAVLinkMessage) -> None:
        counts[message.get_type()] = counts.get(message.get_type(), 0) + 1

    stop = craft.link.listen(on_message)
    try:
        await companion.wait_for(RATE_WINDOW_S)
    finally:
        stop()
    return counts


async def _connect(companion: Companion, craft: Craft) -> Item | None:
    try:
        await companion._connect(craft)  # the flight's own binding (link.wait_vehicle)
    except FlightError as exc:
        return _item(craft.name, "heartbeat", False, str(exc).removeprefix(f"{craft.name}: "),
                     "check the URL / port, the autopilot's MAVLink instance and its system id")
    return None


async def _vehicle_items(companion: Companion, craft: Craft) -> list[Item]:
    items = [*identity_items(craft), mode_item(craft)]
    try:
        await companion._configure(craft)  # message rates as the flight asks them
    except FlightError as exc:
        items.append(_item(craft.name, "configure", False, str(exc), "see the parameters below"))
    items += await param_items(craft, companion.mission.airframe.hover_thrust_normalized,
                               companion.options.identity.system_id)
    counts = await _count(craft, companion)
    items += health_items(craft, companion.clock.now(), need_home=not companion._origins_known)
    return items + link_items(craft, counts, RATE_WINDOW_S, companion.options.rate_hz)


async def checklist(companion: Companion) -> list[Item]:
    """Every item, vehicle by vehicle, then the start geometry (only when every vehicle answered)."""
    answers = await asyncio.gather(*(_connect(companion, craft) for craft in companion.crafts))
    failed = [item for item in answers if item is not None]
    if failed:
        return failed
    items = [item for craft in companion.crafts for item in await _vehicle_items(companion, craft)]
    if not all(i.ok for i in items):
        return [*items, _item("", "start geometry", False, "not checked", "fix the items above first")]
    try:
        if not companion._origins_known:
            companion._align_origins()  # the flight's origin alignment
    except (FlightError, LinkError) as exc:
        return [*items, _item("", "start state", False, str(exc), "place the vehicles on the ground, disarmed")]
    await companion.next_tick()  # measured states in the aligned frame
    return items + geometry_items(companion)


async def run_preflight(companion: Companion) -> list[Item]:
    """The checklist of ``companion``'s vehicles (its ticker runs; nothing is armed or streamed)."""
    out: list[Item] = []

    async def script() -> None:
        out.extend(await checklist(companion))

    await companion._run(script())  # the ticker alongside, as hold_on_ground does
    return out


def render(items: list[Item]) -> list[str]:
    """One line per item: ✔/✘, vehicle, item, detail and the fix of a ✘."""
    lines = []
    for item in items:
        mark = "✔" if item.ok else "✘"
        who = item.vehicle or "formation"
        fix = f"  → fix: {item.fix}" if item.fix else ""
        lines.append(f"{mark} {who:<10} {item.name:<24} {item.detail}{fix}")
    passed = sum(i.ok for i in items)
    lines.append(f"preflight: {passed}/{len(items)} passed" + ("" if passed == len(items) else " — not ready to fly"))
    return lines
