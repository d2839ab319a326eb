"""Saturation and anti-windup (docs/control.md, "Saturation and anti-windup").

From a 3 m initial error at the paper mission's 50 deg tilt limit the tuned ANSTS-SMC converges
and D̂ stays far inside its projection bound; with the anti-windup off (or the roll/pitch error
clamp off) the same run does not recover.  Plus the unit behaviour of the conditional integration.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.campaign.overrides import load_mission_with
from autopilot.control import smc
from autopilot.control.params import TUNED_POSITION
from autopilot.inprocess import simulate
from sitl import kernel as K

TRIAL = Path(__file__).resolve().parents[2] / "missions" / "trials" / "initial-error.toml"
TILT_50 = f"limits.tilt_max={math.radians(50.0)!r}"


def _fly(*sets: str, controller: str = "ansts"):
    mission = load_mission_with(TRIAL, [TILT_50, "duration_s=8.0", *sets])
    res = simulate(mission, controller=controller)
    lg = res.log[:, 0]  # the leader, 3 m north of its reference at t = 0
    err = lg[:, K.L_POS:K.L_POS + 2] - lg[:, K.L_REF_POS:K.L_REF_POS + 2]
    return res.t, np.hypot(err[:, 0], err[:, 1]), lg[:, K.L_D_HAT:K.L_D_HAT + 2]


def _settle(t, e_xy, band=0.02):
    outside = np.nonzero(~(e_xy <= band))[0]
    return 0.0 if outside.size == 0 else (math.inf if outside[-1] == len(t) - 1 else float(t[outside[-1] + 1]))


# Bound on the time to +-2 cm from 3 m at 50 deg: accelerating at the tilt limit (g tan 50 deg
# = 11.7 m/s^2) and braking at it covers 3 m in 2 sqrt(3 / 11.7) = 1.0 s; the surface's
# (s + 3)^3 tail from ~0.5 m to 2 cm takes about ln(25) / 3 ~ 1.1 s plus its overshoot; measured
# 2.2 s.  4 s leaves room for the attitude loop's lag without admitting a limit cycle (the
# wound-up runs never settle).
SETTLE_BOUND_S = 4.0


def test_ansts_recovers_from_3_m_at_the_50_deg_limit_with_d_hat_well_inside_its_bound() -> None:
    t, e_xy, d_hat = _fly()
    assert _settle(t, e_xy) < SETTLE_BOUND_S
    assert e_xy[-1] < 0.02
    assert np.max(np.abs(d_hat)) < 0.2 * TUNED_POSITION.x.d_max  # measured 3.8 m/s^2 of the 50 m/s^2 bound


def test_the_same_run_does_not_recover_with_the_anti_windup_off() -> None:
    t, e_xy, d_hat = _fly(*[f"gains.position.{a}.anti_windup=false" for a in "xyz"])
    assert not _settle(t, e_xy) < SETTLE_BOUND_S
    assert np.max(np.abs(d_hat)) > 0.9 * TUNED_POSITION.x.d_max  # wound up to the projection bound


# A diagonal 4.6 m start with a stiffer plant (a campaign draw, `formation sweep` row 60 of a
# 50 deg initial-error family): the 50 deg tilt step overshoots to ~64 deg, the altitude loop takes
# all the thrust (no attitude authority left: the rotors are at their maximum) and the vehicle
# tumbles -- unless the roll/pitch error clamp ``e_max = 0.05`` rad bounds the attitude loop's rate
# demand (an option, off in the tuned set: it costs the followers their link-delay margin).
DIAGONAL = ["vehicles.leader.start_ned_m=[3.7912118391092795, -2.5714991987835623, -5.0]",
            "plant.a_scale=2.279826331430309", "plant.b_scale=1.4672684011434851", "seed=851852"]


@pytest.mark.parametrize("clamp", [True, False])
def test_the_roll_pitch_error_clamp_keeps_a_large_tilt_step_flyable(clamp: bool) -> None:
    sets = [f"gains.attitude.{a}.e_max=0.05" for a in ("roll", "pitch")] if clamp else []
    t, e_xy, _ = _fly(*DIAGONAL, *sets)
    assert (_settle(t, e_xy) < SETTLE_BOUND_S) == clamp


@pytest.mark.parametrize("anti_windup", [True, False])
def test_pid_recovers_from_3_m_at_the_50_deg_limit_only_with_its_anti_windup(anti_windup: bool) -> None:
    t, e_xy, _ = _fly(f"gains.pid.anti_windup={str(anti_windup).lower()}", controller="pid")
    assert (_settle(t, e_xy) < SETTLE_BOUND_S) == anti_windup  # measured: 2.55 s; off: 11 m away, flipped


def test_conditional_integration_holds_only_the_increments_that_deepen_the_saturation() -> None:
    g = TUNED_POSITION.x.pack()
    # e > 0, e' = 0: S > 0, so v and D_hat decrease (u more negative)
    for saturated, moves in ((0.0, True), (-1.0, False), (1.0, True)):
        state = np.zeros(2)
        smc.sts_axis_limited(2.0, 0.0, 0.0, state, g, 0.01, True, saturated)
        assert (state[smc.STATE_V] < 0.0 and state[smc.STATE_D_HAT] < 0.0) == moves, saturated
    off = g.copy()
    off[smc.AXIS_ANTI_WINDUP] = 0.0  # the switch off: integrates whatever the saturation
    state = np.zeros(2)
    smc.sts_axis_limited(2.0, 0.0, 0.0, state, off, 0.01, True, -1.0)
    assert state[smc.STATE_V] < 0.0 and state[smc.STATE_D_HAT] < 0.0


def test_the_error_clamp_bounds_the_surface_and_is_inert_inside_it() -> None:
    g = TUNED_POSITION.x.pack()
    clamped = g.copy()
    clamped[smc.AXIS_E_MAX] = 0.5
    z = np.zeros(2)
    assert smc.sts_axis(0.3, -0.2, 0.0, z, clamped, 0.01, False) == smc.sts_axis(0.3, -0.2, 0.0, z, g, 0.01, False)
    u_far, s_far = smc.sts_axis(30.0, -0.2, 0.0, z, clamped, 0.01, False)
    assert s_far == smc.sts_axis(0.5, -0.2, 0.0, z, g, 0.01, False)[1]  # S reads e = e_max
    assert (u_far, s_far) == smc.sts_axis(1e3, -0.2, 0.0, z, clamped, 0.01, False)  # nothing beyond grows
    assert abs(s_far) < abs(smc.sts_axis(30.0, -0.2, 0.0, z, g, 0.01, False)[1]) / 10.0
