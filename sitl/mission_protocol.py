"""A vehicle's side of the MAVLink mission protocol, for the mission, fence and rally plan types.

It follows PX4's ``MavlinkMissionManager`` (src/modules/mavlink/mavlink_mission.cpp): one
transfer at a time (state IDLE, SENDLIST = download, GETLIST = upload) with one partner;

- upload: MISSION_COUNT -> MISSION_REQUEST_INT (MISSION_REQUEST after a legacy MISSION_ITEM) per
  item -> MISSION_ITEM_INT ... -> MISSION_ACK; the request is repeated every
  ``RETRY_TIMEOUT_S`` until its item arrives, an item out of sequence is ignored (its request is
  repeated), a refused item ends the upload with its MAV_MISSION_RESULT, and the stored plan is
  replaced only when all items arrived;
- download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT (or legacy
  MISSION_REQUEST, answered with MISSION_ITEM) -> MISSION_ITEM_INT ..., MISSION_ACK ends it;
- MISSION_CLEAR_ALL -> MISSION_ACK; MISSION_SET_CURRENT -> MISSION_CURRENT;
- a transfer with no message from its partner for ``PROTOCOL_TIMEOUT_S`` ends with
  STATUSTEXT "Operation timeout" and no MISSION_ACK, as PX4 does.

Where PX4 stays silent this SITL answers (docs/sitl.md lists it): a MISSION_REQUEST(_INT) with no
transfer, or of another plan type, gets MISSION_ACK MAV_MISSION_ERROR; a MISSION_COUNT of an
unknown plan type gets MAV_MISSION_UNSUPPORTED (PX4: NO_SPACE, or ACCEPTED for a count of 0);
MISSION_WRITE_PARTIAL_LIST gets MAV_MISSION_UNSUPPORTED.  Items are checked by
``sitl.mission_items``; the flight is ``sitl.mission_runner``.
"""

from __future__ import annotations

from enum import Enum
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from .mission_items import MAX_COUNT, MissionItem, check_item, item_from_message

if TYPE_CHECKING:
    from .firmware import Firmware

PROTOCOL_TIMEOUT_S = 5.0  # PX4's MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT
RETRY_TIMEOUT_S = 0.25  # PX4's MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT
CURRENT_PERIOD_S = 1.0  # MISSION_CURRENT stream (PX4: its slow rate limiter)
REACHED_REPEATS = 10  # PX4 repeats the last MISSION_ITEM_REACHED this many times on the slow stream

MISSION, FENCE, RALLY = mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY
PLAN_TYPES = (MISSION, FENCE, RALLY)


class State(Enum):
    IDLE = "idle"
    SENDLIST = "sendlist"  # a download
    GETLIST = "getlist"  # an upload


class MissionProtocol:
    """The stored plans of one ``Firmware`` and its mission-protocol transfers."""

    def __init__(self, firmware: Firmware) -> None:
        self._fw = firmware
        self.plans: dict[int, list[MissionItem]] = {t: [] for t in PLAN_TYPES}
        self.current_seq = 0
        self.state = State.IDLE
        self.timeouts = 0  # transfers ended by the protocol timeout
        self.rerequests = 0  # MISSION_REQUESTs repeated after RETRY_TIMEOUT_S
        self._int_mode = True
        self._type = MISSION
        self._partner = (0, 0)
        self._seq = 0  # next item to request (upload) or expected request (download)
        self._count = 0
        self._received: list[MissionItem] = []
        self._current_in_upload = -1
        self._last_recv_us = 0
        self._last_sent_us = 0
        self._next_current_us = 0
        self._last_reached = -1
        self._reached_repeats = 0
        self.on_plan_changed: list[Any] = []  # callables(plan_type) run when a plan is replaced or cleared

    # --- sending ---------------------------------------------------------------------------------

    def _ack(self, to: tuple[int, int], result: int, plan_type: int | None = None) -> None:
        kind = self._type if plan_type is None else plan_type
        self._fw.send(mavlink.MAVLink_mission_ack_message(to[0], to[1], result, kind))

    def _request(self) -> None:
        self._last_sent_us = self._fw.clock.now_us
        cls = mavlink.MAVLink_mission_request_int_message if self._int_mode else mavlink.MAVLink_mission_request_message
        self._fw.send(cls(self._partner[0], self._partner[1], self._seq, self._type))

    def send_current(self) -> None:
        total = len(self.plans[MISSION])
        self._fw.send(
            mavlink.MAVLink_mission_current_message(
                self.current_seq, total if total > 0 else 0xFFFF, self._fw.mission_runner.mission_state(), 0
            )
        )

    def send_reached(self, seq: int) -> None:
        self._last_reached, self._reached_repeats = seq, 0
        self._fw.send(mavlink.MAVLink_mission_item_reached_message(seq))

    # --- addressing ------------------------------------------------------------------------------

    def _for_us(self, msg: Any) -> bool:
        """PX4's CHECK_SYSID_COMPID_MISSION: our system, and our component, the mission planner's or all."""
        ident = self._fw.identity
        ok = msg.target_system == ident.sysid and msg.target_component in (
            ident.compid,
            mavlink.MAV_COMP_ID_MISSIONPLANNER,
            mavlink.MAV_COMP_ID_ALL,
        )
        if not ok:
            self._fw.stats.foreign += 1
        return ok

    @staticmethod
    def _source(msg: Any) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _heard(self) -> None:
        self._last_recv_us = self._fw.clock.now_us

    # --- upload ----------------------------------------------------------------------------------

    def on_count(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        src, kind = self._source(msg), msg.mission_type
        if self.state is State.GETLIST:
            self._heard()
            if src != self._partner:
                self._ack(src, mavlink.MAV_MISSION_ERROR)
            elif self._seq == 0:  # our first request was lost: ask again
                self._request()
            else:
                self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
                self._ack(self._partner, mavlink.MAV_MISSION_ERROR)
            return
        if self.state is State.SENDLIST:
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "WPM: IGN MISSION_COUNT: Busy")
            self._ack(src, mavlink.MAV_MISSION_ERROR)
            return
        self._heard()
        if kind not in PLAN_TYPES:
            self._ack(src, mavlink.MAV_MISSION_UNSUPPORTED, kind)
            return
        self._partner, self._type = src, kind
        if msg.count > MAX_COUNT[kind]:
            self._ack(src, mavlink.MAV_MISSION_NO_SPACE)
            return
        if msg.count == 0:
            self._replace(kind, [], 0)
            self._ack(src, mavlink.MAV_MISSION_ACCEPTED)
            return
        self.state, self._seq, self._count = State.GETLIST, 0, msg.count
        self._received, self._current_in_upload = [], -1
        self._request()

    def on_item_int(self, msg: Any) -> None:
        self._int_mode = True
        self._on_item(msg)

    def on_item(self, msg: Any) -> None:
        self._int_mode = False
        self._on_item(msg)

    def _on_item(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        src = self._source(msg)
        if src != self._partner:
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "REJ. MIS ITEM: partner id mismatch")
            self._ack(src, mavlink.MAV_MISSION_DENIED, msg.mission_type)  # PX4: STATUSTEXT only
            return
        if msg.mission_type != self._type:
            self._ack(self._partner, mavlink.MAV_MISSION_ERROR)
            return
        if self.state is State.IDLE:
            if self._seq == msg.seq + 1:  # the last item again: our ACK was lost
                self._ack(self._partner, mavlink.MAV_MISSION_ACCEPTED)
            else:
                self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: No transfer")
                self._ack(self._partner, mavlink.MAV_MISSION_ERROR)
            return
        if self.state is State.SENDLIST:
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Busy")
            self._ack(self._partner, mavlink.MAV_MISSION_ERROR)
            return
        self._heard()
        if msg.seq != self._seq:
            return  # out of sequence: ignored, the retry timer requests the expected one again
        item = item_from_message(msg, self._int_mode)
        result = check_item(item, self._type)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Invalid item")
            self.state = State.IDLE
            self._ack(self._partner, result)
            return
        if msg.current:
            self._current_in_upload = msg.seq
        self._received.append(item)
        self._seq = msg.seq + 1
        if self._seq < self._count:
            self._request()
            return
        self.state = State.IDLE
        self._replace(self._type, self._received, max(self._current_in_upload, 0))
        self._ack(self._partner, mavlink.MAV_MISSION_ACCEPTED)

    def _replace(self, kind: int, items: list[MissionItem], current: int) -> None:
        self.plans[kind] = list(items)
        if kind == MISSION:
            self.current_seq = current
            self._last_reached = -1
        for callback in self.on_plan_changed:
            callback(kind)

    # --- download --------------------------------------------------------------------------------

    def on_request_list(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        src = self._source(msg)
        if self.state is State.SENDLIST and self._seq == self._count:
            self.state = State.IDLE  # everything was sent; the final ACK was lost
        same = self.state is State.SENDLIST and msg.mission_type == self._type and src == self._partner
        if self.state is not State.IDLE and not same:
            self._fw.say(mavlink.MAV_SEVERITY_INFO, "Mission download request ignored, already active")
            return
        self._heard()
        self.state, self._type, self._partner, self._seq = State.SENDLIST, msg.mission_type, src, 0
        self._count = len(self.plans.get(self._type, []))
        self._last_sent_us = self._fw.clock.now_us
        self._fw.send(mavlink.MAVLink_mission_count_message(src[0], src[1], self._count, self._type))

    def on_request_int(self, msg: Any) -> None:
        self._int_mode = True
        self._on_request(msg)

    def on_request(self, msg: Any) -> None:
        self._int_mode = False
        self._on_request(msg)

    def _on_request(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        src = self._source(msg)
        if self.state is State.IDLE:
            self._ack(src, mavlink.MAV_MISSION_ERROR, msg.mission_type)  # PX4: silently ignored
            return
        if src != self._partner:
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: partner id mismatch")
            return
        if self.state is State.GETLIST:
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
            return
        if msg.mission_type != self._type:
            self._ack(src, mavlink.MAV_MISSION_ERROR, msg.mission_type)  # PX4: ignored with a warning
            return
        self._heard()
        if msg.seq == self._seq and self._seq < self._count:
            self._seq += 1
        elif msg.seq != self._seq - 1:  # neither the next item nor the last one again
            self.state = State.IDLE
            self._ack(self._partner, mavlink.MAV_MISSION_ERROR)
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Req. WP was unexpected")
            return
        item = self.plans[self._type][msg.seq]
        current = 1 if self._type == MISSION and msg.seq == self.current_seq else 0
        self._last_sent_us = self._fw.clock.now_us
        self._fw.send(item.message(self._partner, msg.seq, current, self._type, self._int_mode))

    def on_ack(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        if self._source(msg) != self._partner:
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "REJ. WP CMD: partner id mismatch")
            return
        download_done = self.state is State.SENDLIST and msg.mission_type == self._type
        upload_cancelled = self.state is State.GETLIST and msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
        if download_done or upload_cancelled:
            self.state = State.IDLE

    # --- clear, current --------------------------------------------------------------------------

    def on_clear_all(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        if self.state is not State.IDLE:
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "WPM: IGN CLEAR CMD: Busy")
            return
        self._heard()
        kind = msg.mission_type
        if kind == mavlink.MAV_MISSION_TYPE_ALL:
            for plan_type in PLAN_TYPES:
                self._replace(plan_type, [], 0)
        elif kind in PLAN_TYPES:
            self._replace(kind, [], 0)
        else:
            self._ack(self._source(msg), mavlink.MAV_MISSION_UNSUPPORTED, kind)
            return
        self._ack(self._source(msg), mavlink.MAV_MISSION_ACCEPTED, kind)

    def set_current(self, seq: int) -> bool:
        """Make ``seq`` the current mission item (MISSION_CURRENT follows); False if it is not in the list."""
        if not 0 <= seq < len(self.plans[MISSION]):
            return False
        self.current_seq = seq
        self._fw.mission_runner.restart_at(seq)
        self.send_current()
        return True

    def on_set_current(self, msg: Any) -> None:
        if not self._for_us(msg):
            return
        if self.state is not State.IDLE:
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "WPM: IGN WP CURR CMD: Busy")
        elif not self.set_current(msg.seq):
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "WPM: WP CURR CMD: Not in list")

    def on_write_partial_list(self, msg: Any) -> None:
        if self._for_us(msg):  # PX4 does not implement partial uploads (and says nothing)
            self._ack(self._source(msg), mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type)

    # --- per tick --------------------------------------------------------------------------------

    def tick(self) -> None:
        """Retries, the protocol timeout and the MISSION_CURRENT stream, at the end of a tick."""
        now = self._fw.clock.now_us
        if now >= self._next_current_us:
            self._next_current_us = now + round(CURRENT_PERIOD_S * 1e6)
            self.send_current()
            if self.plans[MISSION] and self._last_reached >= 0 and self._reached_repeats < REACHED_REPEATS:
                self._reached_repeats += 1
                self._fw.send(mavlink.MAVLink_mission_item_reached_message(self._last_reached))
        if self.state is State.IDLE:
            return
        if self.state is State.GETLIST and now - self._last_sent_us > RETRY_TIMEOUT_S * 1e6:
            self.rerequests += 1
            self._request()
        elif now - self._last_recv_us > PROTOCOL_TIMEOUT_S * 1e6:
            self.timeouts += 1
            self.state = State.IDLE
            self._fw.say(mavlink.MAV_SEVERITY_CRITICAL, "Operation timeout")

    def handlers(self) -> dict[str, Any]:
        """Message type -> handler, for the firmware's dispatch table."""
        return {
            "MISSION_COUNT": self.on_count,
            "MISSION_ITEM_INT": self.on_item_int,
            "MISSION_ITEM": self.on_item,
            "MISSION_REQUEST_LIST": self.on_request_list,
            "MISSION_REQUEST_INT": self.on_request_int,
            "MISSION_REQUEST": self.on_request,
            "MISSION_ACK": self.on_ack,
            "MISSION_CLEAR_ALL": self.on_clear_all,
            "MISSION_SET_CURRENT": self.on_set_current,
            "MISSION_WRITE_PARTIAL_LIST": self.on_write_partial_list,
        }
