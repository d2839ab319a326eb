"""Which HEARTBEATs of a bound vehicle count: its own identity, and state changes seen twice in a row.

A vehicle handle is bound to the identity of the HEARTBEAT that revealed it: autopilot, MAV_TYPE
and MAVLink version.  A HEARTBEAT claiming the same ids with another identity (an ArduPilot
submarine in place of a PX4 quadrotor, a MAVLink 1 frame from a MAVLink 2 autopilot) is rejected
(``identity``) and changes nothing.  A HEARTBEAT reporting another arming state or mode than the
confirmed one becomes the confirmed HEARTBEAT only when the next one reports the same again
(``confirmations`` in a row); a single divergent HEARTBEAT is dropped (``unconfirmed``) as soon as
one contradicts it.  HEARTBEATs that repeat the confirmed state refresh it at once.
"""

from __future__ import annotations

from .dialect import MAVLinkMessage
from .telemetry import Heartbeat

__all__ = ["HeartbeatFilter", "mavlink_version"]

_MAVLINK1_MARKER = 0xFE


def mavlink_version(message: MAVLinkMessage) -> int:
    """1 or 2: the framing ``message`` arrived in."""
    buffer = message.get_msgbuf()
    return 1 if buffer and buffer[0] == _MAVLINK1_MARKER else 2


def _state(heartbeat: Heartbeat) -> tuple[int, int]:
    return heartbeat.base_mode, heartbeat.custom_mode


class HeartbeatFilter:
    """The confirmed HEARTBEAT of one bound vehicle."""

    def __init__(self, confirmations: int = 2) -> None:
        if confirmations < 1:
            raise ValueError(f"confirmations must be at least 1, got {confirmations}")
        self.confirmations = confirmations
        self.identity: tuple[int, int, int] | None = None
        """(autopilot, MAV_TYPE, MAVLink version) of the bound vehicle, from its first HEARTBEAT."""
        self.confirmed: Heartbeat | None = None
        self._candidate: Heartbeat | None = None
        self._candidate_seen = 0

    def offer(self, heartbeat: Heartbeat, version: int) -> str | None:
        """Account for one HEARTBEAT; a rejection reason for the counters (``None``: taken or pending)."""
        identity = (heartbeat.autopilot, heartbeat.vehicle_type, version)
        if self.identity is None:
            self.identity = identity
        elif identity != self.identity:
            return "identity"
        if self.confirmed is None or _state(heartbeat) == _state(self.confirmed):
            self.confirmed = heartbeat
            return self._drop_candidate()
        if self._candidate is not None and _state(heartbeat) == _state(self._candidate):
            self._candidate_seen += 1
        else:
            reason = self._drop_candidate()
            self._candidate, self._candidate_seen = heartbeat, 1
            if reason is not None:
                return reason
        if self._candidate_seen >= self.confirmations:
            self.confirmed = heartbeat
            self._candidate, self._candidate_seen = None, 0
        return None

    def _drop_candidate(self) -> str | None:
        dropped = self._candidate is not None
        self._candidate, self._candidate_seen = None, 0
        return "unconfirmed" if dropped else None
