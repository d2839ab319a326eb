"""How the companion flies (``FlyOptions``, from `formation fly`'s flags)."""

from __future__ import annotations

from dataclasses import dataclass

from link import COMPANION, CommandPolicy, Identity, mavlink


@dataclass(frozen=True)
class FlyOptions:
    controller: str | None = None  # default: the mission's
    gains: str | None = None  # default: the mission's [fly].gains, else its [controller].gains
    rate_hz: float = 100.0
    delay_compensation: bool = True
    lost_after_s: float = 0.5  # telemetry silence after which a vehicle is lost
    connect_timeout_s: float = 30.0
    healthy_timeout_s: float = 30.0
    stream_lead_s: float = 1.5  # setpoints stream this long before OFFBOARD is requested (PX4's guide: >= 1 s;
    # its firmware needs only one setpoint younger than COM_OF_LOSS_T)
    land_timeout_s: float = 240.0
    disarm_after_s: float = 5.0  # landed this long and still armed: disarm explicitly
    command_policy: CommandPolicy = CommandPolicy()
    identity: Identity = COMPANION  # who the companion speaks as (link.connection; --identity; docs/fly.md)


DEFAULT_OPTIONS = FlyOptions()

_MAV_TYPES = {"onboard": mavlink.MAV_TYPE_ONBOARD_CONTROLLER, "gcs": mavlink.MAV_TYPE_GCS}


def parse_identity(text: str) -> Identity:
    """``SYSID[:COMPID[:onboard|gcs]]`` (component default 191, type default onboard); ValueError otherwise."""
    parts = text.strip().split(":")
    try:
        if not 1 <= len(parts) <= 3:
            raise ValueError
        system = int(parts[0])
        component = int(parts[1]) if len(parts) > 1 else mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
        mav_type = _MAV_TYPES[parts[2]] if len(parts) > 2 else mavlink.MAV_TYPE_ONBOARD_CONTROLLER
        return Identity(system, component, mav_type)
    except (ValueError, KeyError):
        raise ValueError(f"expected SYSID[:COMPID[:onboard|gcs]] (1..255, 0..255), got {text!r}") from None
