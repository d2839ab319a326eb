"""A vehicle's setpoint intake under PX4's offboard contract.

``SetpointIntake`` takes SET_ATTITUDE_TARGET / SET_POSITION_TARGET_LOCAL_NED addressed to its
vehicle, decodes them for the vehicle's kind (``sitl.setpoints``), keeps the latest usable one, its
time and its PX4 control-mode flags.  ``ready`` is PX4's offboard signal (``sitl.offboard``): a
setpoint younger than COM_OF_LOSS_T whose type has the estimates it needs; OFFBOARD engages only
with it and the supervisor's offboard-loss failsafe fires without it.  Every decoded setpoint
passes PX4's saturations first (``sitl.limits``: clamped, or rejected and counted in ``limits.stats``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .limits import SetpointLimits
from .offboard import ControlMode, Estimates, available, control_mode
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

class SetpointIntake:
    """The offboard setpoints one ``Firmware`` received: the latest, when it came and what it controls."""

    def __init__(self, firmware: Firmware) -> None:
        self._fw = firmware
        self.setpoint: Setpoint | None = None
        self.control_mode: ControlMode | None = None  # PX4's offboard_control_mode of the latest
        self.last_setpoint_us: int | None = None
        self.estimates = Estimates()  # the SITL estimates the true state: valid unless a test says not
        self.limits = SetpointLimits(firmware.params)

    @property
    def ready(self) -> bool:
        """PX4's offboard signal: the latest setpoint is younger than COM_OF_LOSS_T and its estimates are valid."""
        fw = self._fw
        return available(self.control_mode, self.last_setpoint_us, fw.clock.now_us, fw.params["COM_OF_LOSS_T"],
                         self.estimates)

    def accept(self, setpoint: Setpoint | None) -> None:
        """Keep ``setpoint``, its time and flags; None (unusable) is only counted."""
        if setpoint is not None:
            setpoint = self.limits.apply(setpoint, self._fw.home, self._fw.model.position_ned)
        if setpoint is None:
            self._fw.stats.bad_setpoints += 1
            return
        self.last_setpoint_us = self._fw.clock.now_us
        self.setpoint = setpoint
        self.control_mode = control_mode(setpoint)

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
