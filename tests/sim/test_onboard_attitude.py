"""The realistic vehicle's onboard attitude cascade (autopilot.control.rate_loop) against its design.

Design (docs/realism.md, "The onboard attitude loop"): with the rate D = rate P x tau and the D
term on the rate error, the rate loop from setpoint to rate is k_p / (s + k_p) when the true
rotor lag is tau; the attitude P then closes ``s^2 + k_p s + k_att k_p`` -- with the defaults
(k_p = 80, k_att = 20) a double pole at s = -40, critically damped: no overshoot, a 2 % settling
time of 5.8 / 40 = 0.15 s.  The bounds below leave room for the 30 Hz derivative filter, the
1 kHz step and the rotor limits, but not for an underdamped loop.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from autopilot.control.params import GAIN_SETS, QUAD_GRAVITY, QUAD_MASS, QUAD_ROTOR_MAX, QuadParams
from autopilot.control.rate_loop import OnboardAttitudeGains
from autopilot.control.smc import STATE_N
from autopilot.inprocess import simulate
from autopilot.mission import parse_mission
from sitl import kernel as K
from sitl import rigid_body as RB
from sitl.config import RealisticConfig
from sitl.physics import ACT_N, Q_EUL, Q_N
from sitl.plant import quad_onboard_step

DT = 1e-3
MISSION = Path(__file__).resolve().parents[2] / "missions" / "paper-spiral-realistic.toml"


def _roll_step(amp: float, tau: float = 0.03, b_scale: float = 1.0, onboard: OnboardAttitudeGains | None = None,
               seconds: float = 1.0) -> np.ndarray:
    """Roll of a hovering realistic quad after a roll setpoint step of ``amp`` (held thrust)."""
    air = QuadParams()
    cfg = dataclasses.replace(RealisticConfig(), rotor_time_constant_s=tau, onboard=onboard or OnboardAttitudeGains())
    plant = RB.realistic_vector(air.model_vector(1.0, b_scale), air, cfg, None, 0, DT)
    x = np.zeros(RB.X_N)
    x[2] = -10.0
    act = np.zeros(ACT_N)
    att_gains = GAIN_SETS["tuned"].attitude.pack()
    att_state = np.zeros((3, STATE_N))
    sp = np.array([amp, 0.0, 0.0])
    hover = plant[QUAD_MASS] * plant[QUAD_GRAVITY] / (4.0 * plant[QUAD_ROTOR_MAX])
    out = np.zeros(int(round(seconds / DT)))
    for k in range(out.size):
        thrust = hover / max(math.cos(x[Q_EUL]) * math.cos(x[Q_EUL + 1]), 0.3)
        quad_onboard_step(x, act, plant, air.model_vector(), np.zeros(3), math.inf, sp, np.zeros(3), thrust, True,
                          att_gains, att_state, DT, False, np.zeros(3), np.zeros(3), np.zeros((5, Q_N)))
        out[k] = x[Q_EUL] if np.isfinite(x[Q_EUL]) else math.inf
    return out


# (rotor tau, true/nominal inertia ratio): the design point, the paper's uncertainty, and the
# margins' corners (tau 12.5-50 ms, the gain 0.7 x 1 to 1.3 x 1.75).
@pytest.mark.parametrize(("tau", "b_scale"), [(0.03, 1.0), (0.03, 1.75), (0.0125, 0.7), (0.05, 0.7), (0.0125, 2.275),
                                              (0.05, 2.275)])
def test_roll_step_settles_without_overshoot(tau: float, b_scale: float) -> None:
    amp = 0.1  # small enough that the rate limit (3.8 rad/s) does not act: k_att amp = 2 rad/s
    y = _roll_step(amp, tau=tau, b_scale=b_scale)
    assert y.max() <= 1.03 * amp, y.max()  # critically damped by design; 3 % for the filter and sampling
    settled = np.flatnonzero(np.abs(y - amp) > 0.02 * amp)
    assert settled.size and (settled[-1] + 1) * DT < 0.30, (settled[-1] + 1) * DT


def test_the_rotor_lag_breaks_a_design_that_ignores_it() -> None:
    # The tuned set's attitude SMC, (s + 60)(s + 120), designed for instant rotors, on the 30 ms
    # lag: it diverges where the cascade settles.
    smc = _roll_step(0.1, onboard=OnboardAttitudeGains(law="smc"), seconds=2.0)
    assert not np.all(np.abs(smc[-500:] - 0.1) < 0.05), smc[-500:].max()
    # Without the lead (rate D = 0) the cascade's rate loop is underdamped at the 30 ms lag.
    no_lead = _roll_step(0.1, onboard=OnboardAttitudeGains(rate_lead_s=0.0))
    assert no_lead.max() > 1.1 * 0.1, no_lead.max()


def _short_mission(uncertainty: bool) -> str:
    text = MISSION.read_text(encoding="utf-8")
    text = re.sub(r"^duration_s = .*$", "duration_s = 45.0", text, count=1, flags=re.M)
    return re.sub(r"^parametric_uncertainty = \w+", f"parametric_uncertainty = {str(uncertainty).lower()}", text,
                  count=1, flags=re.M)


@pytest.mark.parametrize("uncertainty", [True, False])
def test_realistic_mission_flies_ansts_within_10_cm(uncertainty: bool) -> None:
    mission = parse_mission(_short_mission(uncertainty), "<realistic-45s>")
    result = simulate(mission, controller="ansts", seed=1)
    after = result.t >= mission.disturbance.onset_s
    for i, kind in enumerate(result.kinds):
        if kind != "quad":
            continue
        lg = result.log[:, i]
        e = np.hypot(lg[:, K.L_POS] - lg[:, K.L_REF_POS], lg[:, K.L_POS + 1] - lg[:, K.L_REF_POS + 1])
        assert np.all(np.isfinite(e))
        assert e[after].max() <= 0.10, (result.names[i], e[after].max())
        assert math.sqrt(np.mean(e[after] ** 2)) <= 0.03, result.names[i]
