"""The PX4 an offboard companion talks to: one ``Firmware`` per emulated vehicle.

It owns the vehicle's MAVLink behaviour -- modes and arming, commands and their COMMAND_ACKs,
the parameter protocol, setpoint intake under PX4's offboard contract, failsafes, the land
detector, the battery and the telemetry schedule -- and drives its ``QuadModel``/``RoverModel``.
The server calls, once per tick: ``handle`` for every delivered datagram and ``update`` (both at
the tick's start time), then advances the model, then ``after_step`` (at the tick's end time),
which emits the telemetry that is due.  docs/sitl.md describes the behaviour.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.rotation import Vector3

from .battery import Battery
from .clock import SimClock
from .config import DisturbanceConfig
from .endpoint import Datagram, UdpEndpoint
from .modes import UNAVAILABLE_MODES, Mode
from .navigator import Navigator, Phase, Speeds
from .parameters import ParamTable, decode_wire, encode_wire
from .physics import paper_disturbance
from .setpoints import (
    AttitudeSetpoint, BodyRateSetpoint, DriveSetpoint, PositionSetpoint, Pose, Setpoint, attitude_target,
    drive_target, position_target,
)
from .telemetry import MESSAGES, PX4_VERSION, GeoOrigin, Snapshot, Streams, build_heartbeat, build_system_time
from .vehicle_model import QuadModel, RoverModel

log = logging.getLogger(__name__)

FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM param2 that overrides the arming/disarming checks
LAND_DETECT_S = 0.3  # ground contact this long (armed) = landed
OFFBOARD_STREAM_MIN_S = 1.0  # setpoints must have been streaming this long before OFFBOARD engages
OFFBOARD_STREAM_MAX_GAP_S = 0.5  # ... with no gap longer than this (>= 2 Hz)
NAN3 = (math.nan, math.nan, math.nan)

CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)


class FailsafeAction(Enum):
    HOLD = "hold"
    RTL = "rtl"
    LAND = "land"
    DISARM = "disarm"


# COM_OBL_RC_ACT: 0-2 (position/altitude/manual: no RC here, so hold), 3 RTL, 4 land, 5 hold, 6 terminate, 7 disarm.
OFFBOARD_LOSS_ACTIONS = {0: FailsafeAction.HOLD, 1: FailsafeAction.HOLD, 2: FailsafeAction.HOLD, 3: FailsafeAction.RTL,
                         4: FailsafeAction.LAND, 5: FailsafeAction.HOLD, 6: FailsafeAction.DISARM,
                         7: FailsafeAction.DISARM}
# NAV_DLL_ACT: 0 disabled, 1 hold, 2 RTL, 3 land, 4 (unused by PX4: hold), 5 terminate, 6 disarm.
DATALINK_LOSS_ACTIONS = {1: FailsafeAction.HOLD, 2: FailsafeAction.RTL, 3: FailsafeAction.LAND, 4: FailsafeAction.HOLD,
                         5: FailsafeAction.DISARM, 6: FailsafeAction.DISARM}


@dataclass(frozen=True)
class Identity:
    index: int  # 0-based position in the server
    name: str
    sysid: int

    @property
    def compid(self) -> int:
        return mavlink.MAV_COMP_ID_AUTOPILOT1


@dataclass(frozen=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT, normalised (COMMAND_INT's x, y are params 5, 6)."""

    source: tuple[int, int]
    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None  # COMMAND_INT only
    confirmation: int

    @property
    def key(self) -> tuple[Any, ...]:
        """What identifies a retransmission (NaN, "unset", compares equal to NaN here)."""
        return self.command, tuple(None if math.isnan(p) else p for p in self.params), self.frame

    def whole(self, index: int) -> int:
        """Parameter ``index`` (0-based) as an integer; NaN / infinite (unset) read as 0."""
        value = self.params[index]
        return round(value) if math.isfinite(value) else 0


@dataclass
class FirmwareStats:
    """Counters of what the firmware received but did not act on."""

    foreign: int = 0  # addressed to another system or component
    ignored: int = 0  # message types it does not handle
    bad_setpoints: int = 0  # setpoints it could not use (unknown frame, nothing set, wrong vehicle kind)
    retransmissions: int = 0  # COMMAND_LONGs answered from the cache
    handler_errors: int = 0  # messages whose handler raised (a bug: logged)


class Firmware:
    """PX4 as seen over MAVLink by a companion, for one vehicle."""

    def __init__(self, identity: Identity, model: QuadModel | RoverModel, params: ParamTable, clock: SimClock,
                 endpoint: UdpEndpoint, battery: Battery, geo: GeoOrigin, disturbance: DisturbanceConfig) -> None:
        self.identity = identity
        self.model = model
        self.params = params
        self.battery = battery
        self.stats = FirmwareStats()
        self._clock = clock
        self._geo = geo
        self._disturbance = disturbance
        self.mav = mavlink.MAVLink(endpoint, identity.sysid, identity.compid)
        self.streams = Streams(clock.tick_us)
        self.navigator = Navigator()
        self.local_origin: Vector3 = model.position_ned
        self.home: Vector3 = model.position_ned
        self.mode = Mode.AUTO_LOITER
        self.armed = False
        self.landed = True
        self.setpoint: Setpoint | None = None
        self._flown: Setpoint | None = None  # the setpoint the model was last given in OFFBOARD
        self._armed_at_us = 0
        self._airborne_since_arm = False
        self._contact_us = 0
        self._landed_at_us = 0
        self._stream_start_us: int | None = None
        self._last_setpoint_us: int | None = None
        self._last_gcs_heartbeat_us: int | None = None
        self._datalink_lost = False
        self._disturbance_since_us: int | None = None
        self._last_command: dict[tuple[int, int], tuple[tuple[Any, ...], int]] = {}
        self._replies: list[mavlink.MAVLink_message] = []
        self._handlers: dict[str, Callable[[Any], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target,
            "TIMESYNC": self._on_timesync,
            "PING": self._on_ping,
        }
        self._commands: dict[int, Callable[[Command], int]] = {
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            mavlink.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            mavlink.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            mavlink.MAV_CMD_NAV_LAND: lambda cmd: self._request_mode(Mode.AUTO_LAND),
            mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda cmd: self._request_mode(Mode.AUTO_RTL),
            mavlink.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_autopilot_capabilities,
        }
        self._apply_params()

    # --- identity and state ----------------------------------------------------------------------

    @property
    def is_quad(self) -> bool:
        return isinstance(self.model, QuadModel)

    @property
    def mav_type(self) -> int:
        return mavlink.MAV_TYPE_QUADROTOR if self.is_quad else mavlink.MAV_TYPE_GROUND_ROVER

    @property
    def last_setpoint_s(self) -> float | None:
        """Simulation time of the last setpoint accepted (None: never)."""
        return None if self._last_setpoint_us is None else self._last_setpoint_us * 1e-6

    @property
    def offboard_ready(self) -> bool:
        """Setpoints have been streaming long enough (and recently enough) for OFFBOARD."""
        now = self._clock.now_us
        return (self._last_setpoint_us is not None and self._stream_start_us is not None
                and now - self._last_setpoint_us <= OFFBOARD_STREAM_MAX_GAP_S * 1e6
                and now - self._stream_start_us >= OFFBOARD_STREAM_MIN_S * 1e6)

    @property
    def landed_state(self) -> int:
        if not self.is_quad or self.landed:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.mode is Mode.AUTO_TAKEOFF:
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if self.mode in (Mode.AUTO_LAND, Mode.AUTO_RTL) and self.navigator.landing:
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def _arming_refusal(self) -> str | None:
        """Why arming is refused now (None: it is not), in PX4's words."""
        if self.mode in (Mode.AUTO_LAND, Mode.AUTO_RTL, Mode.AUTO_TAKEOFF):
            return f"Arming denied: {self.mode.label} is not armable"
        if self.mode is Mode.OFFBOARD and not self.offboard_ready:
            return "Arming denied: no offboard signal"
        if self.battery.remaining < 0.05:
            return "Arming denied: battery empty"
        return None

    def snapshot(self) -> Snapshot:
        clock = self._clock
        return Snapshot(
            time_usec=clock.now_us, unix_usec=clock.unix_us, mav_type=self.mav_type, mode=self.mode, armed=self.armed,
            armable=self.landed and self._arming_refusal() is None, landed_state=self.landed_state,
            kinematics=self.model.kinematics(), local_origin=self.local_origin, home=self.home, battery=self.battery,
            geo=self._geo,
        )

    # --- sending ---------------------------------------------------------------------------------

    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.mav.send(msg)

    def say(self, severity: int, text: str) -> None:
        """STATUSTEXT, as PX4 reports refusals and failsafes."""
        self.send(mavlink.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))

    def emit_telemetry(self, msg_ids: list[int]) -> None:
        if msg_ids:
            snap = self.snapshot()
            for msg_id in msg_ids:
                self.send(MESSAGES[msg_id][0](snap))

    def send_frame_marker(self) -> None:
        """SYSTEM_TIME that closes a network-lockstep frame."""
        self.send(build_system_time(self.snapshot()))

    def keepalive(self) -> list[bytes]:
        """HEARTBEAT + frame marker packed with sequence number 0 (the main sequence is untouched).

        Network lockstep repeats these until the first setpoint arrives: while time stands still
        they are the same bytes every time, so a late companion sees the vehicle and the run stays
        repeatable.
        """
        encoder = mavlink.MAVLink(None, self.identity.sysid, self.identity.compid)
        snap = self.snapshot()
        return [bytes(build_heartbeat(snap).pack(encoder)), bytes(build_system_time(snap).pack(encoder))]

    # --- per tick --------------------------------------------------------------------------------

    def handle(self, datagram: Datagram) -> None:
        """Act on every message of a delivered datagram; a message that breaks a handler is logged and counted."""
        for msg in datagram.messages:
            handler = self._handlers.get(msg.get_type())
            if handler is None:
                self.stats.ignored += 1
                continue
            try:
                handler(msg)
            except Exception:  # input from the network must never stop the simulation
                self.stats.handler_errors += 1
                log.exception("%s: %s not handled", self.identity.name, msg.get_type())

    def update(self) -> None:
        """Failsafes, mode logic and the model's control mode for the tick that starts now."""
        self._check_failsafes()
        self._update_disturbance()
        if isinstance(self.model, QuadModel):
            self._control_quad(self.model)
        else:
            self._control_rover(self.model)

    def after_step(self) -> None:
        """Land detector, battery, mode completion and telemetry at the tick's end time."""
        dt = self._clock.tick_s
        self._detect_landing()
        self.battery.update(dt, self.model.load_fraction, powered=self.armed)
        if self.mode is Mode.AUTO_TAKEOFF and self.navigator.phase is Phase.HOLD:
            self.mode = Mode.AUTO_LOITER  # the navigator holds at the takeoff altitude
        self.emit_telemetry(self.streams.due(self._clock.now_us))

    # --- model control ---------------------------------------------------------------------------

    def _speeds(self) -> Speeds:
        p = self.params
        return Speeds(takeoff=p["MPC_TKO_SPEED"], land=p["MPC_LAND_SPEED"], cruise=p["MPC_XY_CRUISE"],
                      climb=p["MPC_Z_V_AUTO_UP"])

    def _control_quad(self, model: QuadModel) -> None:
        if self.armed and self.mode is Mode.OFFBOARD:
            sp = self.setpoint
            if sp is not self._flown:  # a new setpoint, or OFFBOARD just entered (the model integrates yaw rates)
                if isinstance(sp, AttitudeSetpoint):
                    model.attitude(sp.euler, sp.thrust, sp.rate_ff)
                elif isinstance(sp, BodyRateSetpoint):
                    model.body_rate(sp.rates, sp.thrust)
                elif isinstance(sp, PositionSetpoint):
                    model.position(sp.position, sp.velocity, sp.acceleration, sp.yaw, sp.yaw_rate)
                self._flown = sp
            return
        self._flown = None
        if not self.armed:
            model.motors_off()
        elif self.landed and (self.mode is Mode.AUTO_LOITER or self.navigator.landing):
            model.idle()
        else:
            ref = self.navigator.step(self._clock.tick_s, model.position_ned, self._speeds())
            model.position(ref.position, ref.velocity, NAN3, ref.yaw)

    def _control_rover(self, model: RoverModel) -> None:
        sp = self.setpoint
        if self.armed and self.mode is Mode.OFFBOARD and isinstance(sp, DriveSetpoint):
            model.drive(sp.speed, sp.yaw_rate)
        else:
            model.stop()

    def _update_disturbance(self) -> None:
        if self._disturbance_since_us is None:
            return
        d = self._disturbance
        t = (self._clock.now_us - self._disturbance_since_us) * 1e-6
        a = float(paper_disturbance(np.array(t), d.onset_s, d.ramp_s, d.step_mps2, d.sine_amplitude_mps2,
                                    d.sine_rate_radps))
        self.model.dist[0] = a
        self.model.dist[1] = a

    def _detect_landing(self) -> None:
        if not isinstance(self.model, QuadModel):
            return
        now = self._clock.now_us
        was_landed = self.landed
        if not self.model.grounded:
            self._contact_us = 0
            self.landed = False
        else:
            self._contact_us += self._clock.tick_us
            if not self.armed or self._contact_us >= LAND_DETECT_S * 1e6:
                self.landed = True
        if self.armed and not self.landed:
            self._airborne_since_arm = True
        if self.landed and not was_landed:
            self._landed_at_us = now

    # --- modes, arming, failsafes ----------------------------------------------------------------

    def _enter_mode(self, mode: Mode, takeoff_altitude: float | None = None) -> None:
        self.mode = mode
        if not isinstance(self.model, QuadModel):
            return
        pos, yaw, nav = self.model.position_ned, self.model.yaw, self.navigator
        if mode is Mode.AUTO_TAKEOFF:
            altitude = self.params["MIS_TAKEOFF_ALT"] if takeoff_altitude is None else takeoff_altitude
            nav.takeoff(pos, yaw, self.home[2] - altitude)
        elif mode is Mode.AUTO_LAND:
            nav.land(pos, yaw)
        elif mode is Mode.AUTO_RTL:
            nav.return_to_launch(pos, yaw, self.home, self.home[2] - self.params["RTL_RETURN_ALT"])
        elif mode is Mode.AUTO_LOITER:
            nav.hold(pos, yaw)

    def _request_mode(self, mode: Mode, takeoff_altitude: float | None = None) -> int:
        """Switch to ``mode`` if PX4 would; the MAV_RESULT of the request."""
        if mode in UNAVAILABLE_MODES:
            self.say(mavlink.MAV_SEVERITY_CRITICAL, f"Switching to {mode.label} is currently not available")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        if mode in (Mode.AUTO_TAKEOFF, Mode.AUTO_LAND, Mode.AUTO_RTL):
            if not self.is_quad:
                return mavlink.MAV_RESULT_UNSUPPORTED
            if not self.armed:
                self.say(mavlink.MAV_SEVERITY_CRITICAL, f"{mode.label} denied: disarmed")
                return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        if mode is Mode.OFFBOARD and not self.offboard_ready:
            self.say(mavlink.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        self._enter_mode(mode, takeoff_altitude)
        return mavlink.MAV_RESULT_ACCEPTED

    def _arm(self) -> None:
        self.armed = True
        self._armed_at_us = self._clock.now_us
        self._airborne_since_arm = False
        self.home = self.model.position_ned

    def disarm(self, reason: str) -> None:
        self.armed = False
        self.say(mavlink.MAV_SEVERITY_INFO, f"Disarmed by {reason}")
        if self.mode in (Mode.AUTO_TAKEOFF, Mode.AUTO_LAND, Mode.AUTO_RTL):
            self._enter_mode(Mode.AUTO_LOITER)

    def _failsafe(self, action: FailsafeAction, reason: str) -> None:
        self.say(mavlink.MAV_SEVERITY_CRITICAL, f"Failsafe: {reason}, {action.value}")
        if action is FailsafeAction.DISARM and self.armed:
            self.disarm(reason)
            self._enter_mode(Mode.AUTO_LOITER)
        elif action is FailsafeAction.LAND and self.armed and self.is_quad:
            self._enter_mode(Mode.AUTO_LAND)
        elif action is FailsafeAction.RTL and self.armed and self.is_quad:
            self._enter_mode(Mode.AUTO_RTL)
        else:
            self._enter_mode(Mode.AUTO_LOITER)

    def _check_failsafes(self) -> None:
        now = self._clock.now_us
        p = self.params
        if self.mode is Mode.OFFBOARD and (self._last_setpoint_us is None
                                           or now - self._last_setpoint_us > p["COM_OF_LOSS_T"] * 1e6):
            self._failsafe(OFFBOARD_LOSS_ACTIONS[int(p["COM_OBL_RC_ACT"])], "offboard signal lost")
        action = DATALINK_LOSS_ACTIONS.get(int(p["NAV_DLL_ACT"]))
        if (action is not None and self.armed and not self._datalink_lost and self._last_gcs_heartbeat_us is not None
                and now - self._last_gcs_heartbeat_us > p["COM_DL_LOSS_T"] * 1e6):
            self._datalink_lost = True
            self._failsafe(action, "data link lost")
        if self.armed and self.landed and self.is_quad:
            if self._airborne_since_arm:
                delay, since, reason = p["COM_DISARM_LAND"], self._landed_at_us, "auto disarm after landing"
            else:
                delay, since, reason = p["COM_DISARM_PRFLT"], self._armed_at_us, "auto preflight disarming"
            if delay > 0.0 and now - since >= delay * 1e6:
                self.disarm(reason)

    # --- message handlers ------------------------------------------------------------------------

    def _addressed_to_us(self, msg: Any) -> bool:
        ok = msg.target_system in (0, self.identity.sysid) and msg.target_component in (0, self.identity.compid)
        if not ok:
            self.stats.foreign += 1
        return ok

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.get_srcSystem() != self.identity.sysid:
            self._last_gcs_heartbeat_us = self._clock.now_us
            self._datalink_lost = False

    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:
            self.send(mavlink.MAVLink_timesync_message(self._clock.now_us * 1000, msg.ts1))

    def _on_ping(self, msg: Any) -> None:
        if msg.target_system == 0:  # a request (a reply names its requester)
            self.send(mavlink.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    def _accept_setpoint(self, setpoint: Setpoint | None) -> None:
        if setpoint is None:
            self.stats.bad_setpoints += 1
            return
        now = self._clock.now_us
        last = self._last_setpoint_us
        if last is None or now - last > OFFBOARD_STREAM_MAX_GAP_S * 1e6:
            self._stream_start_us = now
        self._last_setpoint_us = now
        self.setpoint = setpoint

    def _pose(self) -> Pose:
        return Pose(self.model.position_ned, self.model.yaw, self.local_origin)

    def _on_set_attitude_target(self, msg: Any) -> None:
        if not self._addressed_to_us(msg):
            return
        if not self.is_quad:
            self._accept_setpoint(None)
            return
        sp = self.setpoint
        previous = sp.thrust if isinstance(sp, (AttitudeSetpoint, BodyRateSetpoint)) else self.params["MPC_THR_HOVER"]
        self._accept_setpoint(attitude_target(msg, previous))

    def _on_set_position_target(self, msg: Any) -> None:
        if not self._addressed_to_us(msg):
            return
        if isinstance(self.model, RoverModel):
            self._accept_setpoint(drive_target(msg, self.model.yaw, self.model.point_offset))
        else:
            self._accept_setpoint(position_target(msg, self._pose()))

    # --- commands --------------------------------------------------------------------------------

    def _on_command_long(self, msg: Any) -> None:
        if self._addressed_to_us(msg):
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            self._run_command(Command((msg.get_srcSystem(), msg.get_srcComponent()), msg.command, params, None,
                                      msg.confirmation))

    def _on_command_int(self, msg: Any) -> None:
        if self._addressed_to_us(msg):
            params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
            self._run_command(Command((msg.get_srcSystem(), msg.get_srcComponent()), msg.command, params, msg.frame, 0))

    def _run_command(self, cmd: Command) -> None:
        previous = self._last_command.get(cmd.source)
        if cmd.confirmation > 0 and previous is not None and previous[0] == cmd.key:
            self.stats.retransmissions += 1
            self._ack(cmd, previous[1])
            return
        handler = self._commands.get(cmd.command)
        result = mavlink.MAV_RESULT_UNSUPPORTED if handler is None else handler(cmd)
        self._last_command[cmd.source] = (cmd.key, result)
        self._ack(cmd, result)
        for reply in self._replies:
            self.send(reply)
        self._replies.clear()

    def _ack(self, cmd: Command, result: int) -> None:
        self.send(mavlink.MAVLink_command_ack_message(cmd.command, result, 0, 0, cmd.source[0], cmd.source[1]))

    def _cmd_arm_disarm(self, cmd: Command) -> int:
        arm = cmd.whole(0) == 1
        forced = cmd.whole(1) == FORCE_MAGIC
        if arm == self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if not forced and not self.landed:
            self.say(mavlink.MAV_SEVERITY_CRITICAL, f"{'Arming' if arm else 'Disarming'} denied: not landed")
            return mavlink.MAV_RESULT_DENIED
        if not arm:
            self.disarm("external command")
            return mavlink.MAV_RESULT_ACCEPTED
        refusal = None if forced else self._arming_refusal()
        if refusal is not None:
            self.say(mavlink.MAV_SEVERITY_CRITICAL, refusal)
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        self._arm()
        return mavlink.MAV_RESULT_ACCEPTED

    def _cmd_set_mode(self, cmd: Command) -> int:
        if not cmd.whole(0) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED
        mode = Mode.from_main_sub(cmd.whole(1), cmd.whole(2))
        if mode is None:
            return mavlink.MAV_RESULT_DENIED
        return self._request_mode(mode)

    def _cmd_takeoff(self, cmd: Command) -> int:
        """PX4: param7 is AMSL (relative in COMMAND_INT's relative-altitude frames); never below MIS_TAKEOFF_ALT."""
        if not self.is_quad:
            return mavlink.MAV_RESULT_UNSUPPORTED
        minimum = self.params["MIS_TAKEOFF_ALT"]
        altitude = cmd.params[6]
        if not math.isfinite(altitude):
            return self._request_mode(Mode.AUTO_TAKEOFF, minimum)
        if cmd.frame not in (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            altitude -= self._geo.to_geodetic(self.home)[2]  # AMSL -> above home
        if altitude < minimum:
            self.say(mavlink.MAV_SEVERITY_WARNING, f"Using minimum takeoff altitude: {minimum:.2f} m")
            altitude = minimum
        return self._request_mode(Mode.AUTO_TAKEOFF, altitude)

    def _cmd_request_message(self, cmd: Command) -> int:
        msg_id = cmd.whole(0)
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._replies.append(self._autopilot_version())
        elif msg_id in MESSAGES:
            self._replies.append(MESSAGES[msg_id][0](self.snapshot()))
        else:
            return mavlink.MAV_RESULT_DENIED
        return mavlink.MAV_RESULT_ACCEPTED

    def _cmd_set_message_interval(self, cmd: Command) -> int:
        interval = cmd.params[1]
        if not math.isfinite(interval):
            return mavlink.MAV_RESULT_DENIED
        ok = self.streams.set_interval(cmd.whole(0), interval, self._clock.now_us)
        return mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_DENIED

    def _cmd_request_autopilot_capabilities(self, cmd: Command) -> int:
        self._replies.append(self._autopilot_version())
        return mavlink.MAV_RESULT_ACCEPTED

    def _autopilot_version(self) -> mavlink.MAVLink_message:
        major, minor, patch = PX4_VERSION
        version = (major << 24) | (minor << 16) | (patch << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
        uid = 0x5349544C00000000 | self.identity.sysid  # "SITL" + system id
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, version, version, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x26AC, 0x0011, uid, [0] * 18,
        )

    # --- parameters ------------------------------------------------------------------------------

    def _param_value(self, index: int) -> mavlink.MAVLink_message:
        spec = self.params.spec(index)
        return mavlink.MAVLink_param_value_message(spec.name.encode(), encode_wire(spec, self.params.value(index)),
                                                   spec.mav_type, len(self.params), index)

    def _on_param_request_list(self, msg: Any) -> None:
        if self._addressed_to_us(msg):
            for index in range(len(self.params)):
                self.send(self._param_value(index))

    def _on_param_request_read(self, msg: Any) -> None:
        if not self._addressed_to_us(msg):
            return
        index = msg.param_index if msg.param_index >= 0 else self.params.index(msg.param_id)
        if index is not None and 0 <= index < len(self.params):
            self.send(self._param_value(index))

    def _on_param_set(self, msg: Any) -> None:
        if not self._addressed_to_us(msg):
            return
        index = self.params.index(msg.param_id)
        if index is None:
            return
        spec = self.params.spec(index)
        value = decode_wire(spec, msg.param_value, msg.param_type)
        if value is not None and self.params.set(spec.name, value):
            self._apply_params()
        else:
            self.say(mavlink.MAV_SEVERITY_WARNING,
                     f"{spec.name}: value refused, range [{spec.minimum:g}, {spec.maximum:g}]")
        self.send(self._param_value(index))

    def _apply_params(self) -> None:
        """Push the parameters that configure the model into it."""
        p = self.params
        if not isinstance(self.model, QuadModel):
            return
        self.model.configure_plant(p["SIM_MASS"], bool(p["SIM_UNCERT_ON"]))
        self.model.set_hover_thrust(p["MPC_THR_HOVER"])
        self.model.set_xy_speed_max(p["MPC_XY_VEL_MAX"])
        self.model.set_tilt_max(math.radians(p["MPC_TILTMAX_AIR"]))
        if p["SIM_DIST_ON"] and self._disturbance_since_us is None:
            self._disturbance_since_us = self._clock.now_us
        elif not p["SIM_DIST_ON"]:
            self._disturbance_since_us = None
            self.model.dist[:] = 0.0
