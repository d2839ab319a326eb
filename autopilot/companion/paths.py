"""The companion's own references: to the formation start, and to rest after the mission.

The vehicles start on the ground; the mission's references start in the air and moving.  Before
the mission each vehicle flies, with the mission's controller, a quintic from where it is (at
rest) to its start slot that *ends with the slot's velocity and acceleration*, so the controller
sees no reference step at mission t = 0.  After the mission each vehicle follows a quintic from its
last reference state to rest.  ``own_path_loop`` runs such per-vehicle paths through the mission's
``FormationLoop`` arrays (every vehicle its own leader, controller states shared).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.control.formation import REF_ACC, REF_N, REF_POS, REF_VEL, REF_YAW, REF_YAW_ACC, REF_YAW_RATE, rigid_slot
from autopilot.control.loop import KIND_QUAD, M_EUL, M_POS
from autopilot.control.trajectory import ReferenceSamples, Trajectory, quintic_coefficients
from autopilot.formation_loop import FormationLoop
from autopilot.mission import Mission

QUINTIC_PEAK_SPEED = 1.875  # peak / mean speed of a rest-to-rest quintic
MIN_APPROACH_S = 4.0
MIN_STOP_S = 2.0
STOP_DECEL_MPS2 = 1.0  # mean deceleration of the stop path
MIN_SEPARATION_M = 1.0  # approach paths of two vehicles must stay this far apart


MAX_PATH_TICKS = 1_000_000  # no path table longer than this, whatever the caller's bound (10^4 s at 100 Hz)


class PathError(ValueError):
    """A path the companion refuses to fly: two vehicles too close, or a path longer than its bound
    (a diverged reference state: the vehicles are landed instead)."""


@dataclass(frozen=True)
class Quintic(Trajectory):
    """Quintic Hermite from one reference state (REF_* row) to another over ``duration``, then held."""

    start: np.ndarray  # (REF_N,)
    end: np.ndarray  # (REF_N,)
    duration: float

    def evaluate(self, t: np.ndarray) -> ReferenceSamples:
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)[:, None]
        s, e = self.start, self.end
        axes = [*range(REF_POS, REF_POS + 3), REF_YAW]
        rates = [*range(REF_VEL, REF_VEL + 3), REF_YAW_RATE]
        accs = [*range(REF_ACC, REF_ACC + 3), REF_YAW_ACC]
        end_pos = e[axes].copy()
        end_pos[3] = s[REF_YAW] + math.remainder(e[REF_YAW] - s[REF_YAW], 2.0 * math.pi)  # the short way round
        c = quintic_coefficients(s[axes], s[rates], s[accs], end_pos, e[rates], e[accs], self.duration)
        p = sum(c[k] * t**k for k in range(6))
        v = sum(k * c[k] * t ** (k - 1) for k in range(1, 6))
        a = sum(k * (k - 1) * c[k] * t ** (k - 2) for k in range(2, 6))
        return ReferenceSamples(t=t[:, 0], pos=p[:, :3], vel=v[:, :3], acc=a[:, :3], yaw=p[:, 3],
                                yaw_rate=v[:, 3], yaw_acc=a[:, 3])


def raise_references(loop: FormationLoop, mission: Mission) -> float:
    """Shift every reference up so each quad's start slot is ``fly.start_altitude_m`` above the ground.

    Returns the shift (m, >= 0).  The slots move with their leaders, so shifting the leaders'
    tables shifts the whole formation.
    """
    slots = start_slots(loop)
    quads = loop.kind == KIND_QUAD
    if not np.any(quads):
        return 0.0
    lowest_height = float(np.min(mission.plant.ground_down_m - slots[quads, REF_POS + 2]))
    shift = max(0.0, mission.fly.start_altitude_m - lowest_height)
    loop.traj_tables[:, :, REF_POS + 2] -= shift
    return shift


def start_slots(loop: FormationLoop) -> np.ndarray:
    """(n, REF_N): every vehicle's reference state at mission t = 0 (followers: their rigid slot)."""
    out = np.zeros((len(loop.vehicles), REF_N))
    for i in range(len(loop.vehicles)):
        lead = int(loop.leader[i])
        if lead < 0:
            out[i] = loop.traj_tables[loop.traj_index[i], 0]
            continue
        lp = out[lead]
        row = lp.copy()
        row[REF_POS:REF_POS + 3], row[REF_VEL:REF_VEL + 3], row[REF_ACC:REF_ACC + 3] = rigid_slot(
            lp[REF_POS:REF_POS + 3], lp[REF_VEL:REF_VEL + 3], lp[REF_ACC:REF_ACC + 3],
            lp[REF_YAW], lp[REF_YAW_RATE], lp[REF_YAW_ACC], loop.form_offset[i])
        out[i] = row
    return out


def rest_state(meas_row: np.ndarray) -> np.ndarray:
    """REF_* row of a vehicle at rest where it is measured."""
    row = np.zeros(REF_N)
    row[REF_POS:REF_POS + 3] = meas_row[M_POS:M_POS + 3]
    row[REF_YAW] = meas_row[M_EUL + 2]
    return row


def approach_plan(loop: FormationLoop, starts: np.ndarray, speed_mps: float,
                  max_duration_s: float = 120.0) -> tuple[np.ndarray, float]:
    """Paths (n, ticks, REF_N) from rest states ``starts`` to the start slots, and their common duration.

    Everyone arrives together, so the duration (a whole number of loop periods) is the farthest
    vehicle's at ``speed_mps`` peak speed.  A rover's slot is on the ground where it is (its loop
    ignores altitude).  ``PathError`` when that takes longer than ``max_duration_s``.
    """
    ends = start_slots(loop)
    rovers = loop.kind != KIND_QUAD
    ends[rovers, REF_POS + 2] = starts[rovers, REF_POS + 2]
    ends[rovers, REF_VEL + 2] = ends[rovers, REF_ACC + 2] = 0.0
    distance = float(np.max(np.linalg.norm(ends[:, REF_POS:REF_POS + 3] - starts[:, REF_POS:REF_POS + 3], axis=1)))
    needed = max(MIN_APPROACH_S, QUINTIC_PEAK_SPEED * distance / speed_mps)
    _check_duration("approach", needed, max_duration_s, f"the farthest vehicle is {distance:.4g} m from its slot")
    duration = math.ceil(needed / loop.dt) * loop.dt
    return path_tables(starts, ends, duration, loop.dt, max_duration_s=max_duration_s), duration


def _check_duration(what: str, duration: float, bound: float, why: str) -> None:
    if not (math.isfinite(duration) and duration <= bound):  # NaN, inf or too long
        raise PathError(f"the {what} path would take {duration:.4g} s (more than {bound:g} s: {why}); refused")


def stop_paths(states: np.ndarray, max_duration_s: float = 30.0) -> tuple[np.ndarray, float]:
    """Rest states and a common duration that bring reference states ``states`` (n, REF_N) to a stop.

    ``PathError`` when stopping takes longer than ``max_duration_s`` (a reference speed above
    ``max_duration_s * STOP_DECEL_MPS2``, or not finite: a diverged state).
    """
    speeds = np.linalg.norm(states[:, REF_VEL:REF_VEL + 3], axis=1)
    fastest = float(np.max(speeds))
    duration = max(MIN_STOP_S, fastest / STOP_DECEL_MPS2)
    if not np.all(np.isfinite(states)):
        duration = math.inf
    _check_duration("stop", duration, max_duration_s, f"a reference speed of {fastest:.4g} m/s")
    ends = np.zeros_like(states)
    # Where a quintic from (p, v, a) comes to rest with a natural (symmetric) deceleration.
    ends[:, REF_POS:REF_POS + 3] = states[:, REF_POS:REF_POS + 3] + 0.5 * duration * states[:, REF_VEL:REF_VEL + 3]
    ends[:, REF_YAW] = states[:, REF_YAW] + 0.5 * duration * states[:, REF_YAW_RATE]
    return ends, duration


def path_tables(starts: np.ndarray, ends: np.ndarray, duration: float, dt: float, first: float = 0.0,
                max_duration_s: float | None = None) -> np.ndarray:
    """(n, ticks, REF_N): each vehicle's quintic from ``starts[i]`` to ``ends[i]``, sampled every ``dt``
    from ``first`` to ``duration``; ``PathError`` beyond ``max_duration_s`` or ``MAX_PATH_TICKS`` ticks
    (the table is never sized by a diverged number)."""
    bound = duration if max_duration_s is None else max_duration_s
    _check_duration("planned", duration, min(bound, MAX_PATH_TICKS * dt), "bounded by the mission's [safety]")
    if not (np.all(np.isfinite(starts)) and np.all(np.isfinite(ends))):
        raise PathError("a path from or to a state that is not finite; refused")
    t = first + np.arange(int(round((duration - first) / dt)) + 1) * dt
    return np.stack([Quintic(s, e, duration).evaluate(t).table() for s, e in zip(starts, ends, strict=True)])


def check_separation(tables: np.ndarray, names: list[str], dt: float, minimum_m: float = MIN_SEPARATION_M) -> None:
    """``PathError`` when two vehicles' paths come closer than ``minimum_m`` (e.g. they cross)."""
    pos = tables[:, :, REF_POS:REF_POS + 3]
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            gap = np.linalg.norm(pos[i] - pos[j], axis=1)
            k = int(np.argmin(gap))
            if gap[k] < minimum_m:
                raise PathError(f"the paths of {names[i]} and {names[j]} to their start slots come within "
                                f"{gap[k]:.2f} m at t = {k * dt:.1f} s; place the vehicles nearer their slots")


def own_path_loop(loop: FormationLoop, tables: np.ndarray) -> FormationLoop:
    """``loop`` with every vehicle flying its own path ``tables[i]``: same gains, controller states,
    setpoints and current references (the arrays are shared, so switching loops is seamless)."""
    n = len(loop.vehicles)
    return loop.with_fleet(leader=np.full(n, -1, dtype=np.int64), traj_index=np.arange(n, dtype=np.int64),
                           traj_tables=tables)
