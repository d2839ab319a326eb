"""A vehicle's supervision: the offboard-loss and data-link-loss failsafes, auto-disarm and the land detector.

``Supervisor`` watches what the firmware receives (the GCS heartbeat -- MAV_TYPE_GCS only, as in
PX4 -- via ``on_heartbeat``; PX4's offboard signal, via the firmware's ``SetpointIntake``) and the
model's ground contact, and acts on the firmware as PX4 would: a failsafe action, a disarm, the
``landed`` flag.
"""

from __future__ import annotations

from enum import Enum
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from .geofence import Geofence
from .modes import Mode
from .vehicle_model import QuadModel

if TYPE_CHECKING:
    from .firmware import Firmware

LAND_DETECT_S = 0.3  # ground contact this long (armed) = landed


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


class Supervisor:
    """Failsafes, auto-disarm and land detection for one ``Firmware``."""

    def __init__(self, firmware: Firmware) -> None:
        self._fw = firmware
        self._armed_at_us = 0
        self._airborne_since_arm = False
        self._contact_us = 0
        self._landed_at_us = 0
        self._last_gcs_heartbeat_us: int | None = None
        self._datalink_lost = False
        self.geofence = Geofence(firmware)

    def on_arm(self) -> None:
        """The vehicle has just armed: the preflight auto-disarm timer starts now."""
        self._armed_at_us = self._fw.clock.now_us
        self._airborne_since_arm = False

    def on_heartbeat(self, msg: Any) -> None:
        """PX4's GCS link: only a MAV_TYPE_GCS heartbeat counts (an onboard controller's does not)."""
        if msg.type == mavlink.MAV_TYPE_GCS and msg.get_srcSystem() != self._fw.identity.sysid:
            self._last_gcs_heartbeat_us = self._fw.clock.now_us
            self._datalink_lost = False

    # --- failsafes -------------------------------------------------------------------------------

    def check(self) -> None:
        """Geofence, offboard loss, data-link loss and auto-disarm, at the start of a tick."""
        self.geofence.check()
        fw = self._fw
        now = fw.clock.now_us
        p = fw.params
        if fw.mode is Mode.OFFBOARD and not fw.intake.ready:  # PX4's offboard signal lost (sitl.offboard)
            self._failsafe(OFFBOARD_LOSS_ACTIONS[int(p["COM_OBL_RC_ACT"])], "offboard signal lost")
        action = DATALINK_LOSS_ACTIONS.get(int(p["NAV_DLL_ACT"]))
        if (action is not None and fw.armed and not self._datalink_lost and self._last_gcs_heartbeat_us is not None
                and now - self._last_gcs_heartbeat_us > p["COM_DL_LOSS_T"] * 1e6):
            self._datalink_lost = True
            self._failsafe(action, "data link lost")
        if fw.armed and fw.landed and fw.is_quad:
            if self._airborne_since_arm:
                delay, since, reason = p["COM_DISARM_LAND"], self._landed_at_us, "auto disarm after landing"
            else:
                delay, since, reason = p["COM_DISARM_PRFLT"], self._armed_at_us, "auto preflight disarming"
            if delay > 0.0 and now - since >= delay * 1e6:
                fw.disarm(reason)

    def _failsafe(self, action: FailsafeAction, reason: str) -> None:
        fw = self._fw
        fw.say(mavlink.MAV_SEVERITY_CRITICAL, f"Failsafe: {reason}, {action.value}")
        if action is FailsafeAction.DISARM and fw.armed:
            fw.disarm(reason)
            fw.enter_mode(Mode.AUTO_LOITER)
        elif action is FailsafeAction.LAND and fw.armed and fw.is_quad:
            fw.enter_mode(Mode.AUTO_LAND)
        elif action is FailsafeAction.RTL and fw.armed and fw.is_quad:
            fw.enter_mode(Mode.AUTO_RTL)
        else:
            fw.enter_mode(Mode.AUTO_LOITER)

    # --- land detector ---------------------------------------------------------------------------

    def detect_landing(self) -> None:
        """Update the firmware's ``landed`` from the model's ground contact, at the end of a tick."""
        fw = self._fw
        if not isinstance(fw.model, QuadModel):
            return
        now = fw.clock.now_us
        was_landed = fw.landed
        if not fw.model.grounded:
            self._contact_us = 0
            fw.landed = False
        else:
            self._contact_us += fw.clock.tick_us
            if not fw.armed or self._contact_us >= LAND_DETECT_S * 1e6:
                fw.landed = True
        if fw.armed and not fw.landed:
            self._airborne_since_arm = True
        if fw.landed and not was_landed:
            self._landed_at_us = now
