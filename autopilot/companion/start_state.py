"""Where a vehicle found by URL starts, read from its telemetry instead of assumed (``fly --connect``).

With ``--connect`` the companion does not know where the vehicles are in the mission frame: it
places the first vehicle (the anchor) at its start slot horizontally and the others by their
HOME_POSITIONs.  Vertically nothing is assumed: a disarmed quad is on the ground, and its height
comes from what it reports -- EXTENDED_SYS_STATE's landed state, else its altitude above its home
(PX4 and ArduPilot set home where they were powered or armed, on the ground).  A grounded quad
whose mission starts in the air is therefore seen on the ground, and the approach (arm, offboard,
quintics to the start slots) climbs it to its slot: that is its takeoff.

A quad whose report contradicts being on the ground while disarmed (IN_AIR, TAKEOFF or LANDING,
or more than ``GROUND_TOLERANCE_M`` above its home with no landed state) is refused with the
reason: flying it from a guessed altitude could climb it into, or descend it through, something.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from autopilot.mission import Mission
from link import LandedState

from .craft import Craft
from .errors import FlightError

GROUND_TOLERANCE_M = 1.0  # a disarmed quad's altitude above home within this: on the ground (estimator drift)
AIRBORNE = (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING)


def height_above_ground(craft: Craft) -> float:
    """How high the vehicle is above the ground it started from (0 for a rover or a landed quad)."""
    vehicle = craft.link
    position, home = vehicle.position_ned, vehicle.home
    if not craft.is_quad or vehicle.landed_state is LandedState.ON_GROUND or position is None or home is None:
        return 0.0
    return float(home.position[2] - position.position[2])  # NED: up is -z


def refusal(craft: Craft) -> str | None:
    """Why the companion cannot tell this disarmed quad is on the ground (None: it can)."""
    if not craft.is_quad:
        return None
    landed = craft.link.landed_state
    if landed in AIRBORNE:
        return f"reports {landed.name} while disarmed; cannot verify it stands on the ground"
    height = height_above_ground(craft)
    if landed is not LandedState.ON_GROUND and abs(height) > GROUND_TOLERANCE_M:
        return (f"is {height:.1f} m above its home while disarmed and reports no landed state; "
                "cannot verify it stands on the ground")
    return None


def verify(crafts: Sequence[Craft]) -> None:
    """``FlightError`` naming every vehicle whose start state contradicts standing on the ground."""
    reasons = [f"{c.name} {reason}" for c in crafts if (reason := refusal(c)) is not None]
    if reasons:
        raise FlightError("start state: " + "; ".join(reasons))


def anchor_origin(mission: Mission, anchor: Craft, start: Sequence[float]) -> tuple[float, float, float]:
    """The anchor's local origin in the mission frame: at its start slot north and east, on the
    mission's ground (``plant.ground_down_m``) plus its measured height above it."""
    position = anchor.link.position_ned
    assert position is not None  # healthy: fresh LOCAL_POSITION_NED
    local = np.asarray(position.position, dtype=float)
    down = mission.plant.ground_down_m - height_above_ground(anchor)
    return float(start[0] - local[0]), float(start[1] - local[1]), float(down - local[2])
