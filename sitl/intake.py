"""A vehicle's setpoint intake under PX4's offboard contract.

``SetpointIntake`` takes SET_ATTITUDE_TARGET / SET_POSITION_TARGET_LOCAL_NED addressed to its
vehicle, decodes them for the vehicle's kind (``sitl.setpoints``), keeps the latest usable one and
times the stream: OFFBOARD may engage only after setpoints have streamed for
``OFFBOARD_STREAM_MIN_S`` with no gap over ``OFFBOARD_STREAM_MAX_GAP_S`` (``ready``), and the
supervisor's offboard-loss failsafe reads ``last_setpoint_us``.  Every decoded setpoint passes
PX4's saturations first (``sitl.limits``: clamped, or rejected and counted in ``limits.stats``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .limits import SetpointLimits
from .setpoints import (
    AttitudeSetpoint,
    BodyRateSetpoint,
    Pose,
    Setpoint,
    attitude_target,
    drive_target,
    position_target,
)
from .vehicle_model import RoverModel

if TYPE_CHECKING:
    from .firmware import Firmware

OFFBOARD_STREAM_MIN_S = 1.0  # setpoints must have been streaming this long before OFFBOARD engages
OFFBOARD_STREAM_MAX_GAP_S = 0.5  # ... with no gap longer than this (>= 2 Hz)


class SetpointIntake:
    """The offboard setpoints one ``Firmware`` received: the latest, and when the stream started and last ran."""

    def __init__(self, firmware: Firmware) -> None:
        self._fw = firmware
        self.setpoint: Setpoint | None = None
        self.stream_start_us: int | None = None
        self.last_setpoint_us: int | None = None
        self.limits = SetpointLimits(firmware.params)

    @property
    def ready(self) -> bool:
        """Setpoints have been streaming long enough (and recently enough) for OFFBOARD."""
        now = self._fw.clock.now_us
        return (self.last_setpoint_us is not None and self.stream_start_us is not None
                and now - self.last_setpoint_us <= OFFBOARD_STREAM_MAX_GAP_S * 1e6
                and now - self.stream_start_us >= OFFBOARD_STREAM_MIN_S * 1e6)

    def accept(self, setpoint: Setpoint | None) -> None:
        """Keep ``setpoint`` and time the stream; None (unusable) is only counted."""
        if setpoint is not None:
            setpoint = self.limits.apply(setpoint, self._fw.home, self._fw.model.position_ned)
        if setpoint is None:
            self._fw.stats.bad_setpoints += 1
            return
        now = self._fw.clock.now_us
        last = self.last_setpoint_us
        if last is None or now - last > OFFBOARD_STREAM_MAX_GAP_S * 1e6:
            self.stream_start_us = now
        self.last_setpoint_us = now
        self.setpoint = setpoint

    def on_set_attitude_target(self, msg: Any) -> None:
        fw = self._fw
        if not fw.addressed_to_us(msg):
            return
        if not fw.is_quad:
            self.accept(None)
            return
        sp = self.setpoint
        previous = sp.thrust if isinstance(sp, (AttitudeSetpoint, BodyRateSetpoint)) else fw.params["MPC_THR_HOVER"]
        self.accept(attitude_target(msg, previous))

    def on_set_position_target(self, msg: Any) -> None:
        fw = self._fw
        if not fw.addressed_to_us(msg):
            return
        model = fw.model
        if isinstance(model, RoverModel):
            self.accept(drive_target(msg, model.yaw, model.point_offset))
        else:
            self.accept(position_target(msg, Pose(model.position_ned, model.yaw, fw.local_origin)))
