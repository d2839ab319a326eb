"""Delay compensation predicts with the acceleration the quad flies: the command plus the disturbance.

The mechanism (the one 5-cm excess of the 10-seed table, docs/fly.md "Delay compensation"): under
the paper disturbance a quad flies ``u + d`` while its command ``u`` holds ``D̂ ≈ -d`` (2.2 m/s² north
and east).  Predicting with ``u`` alone left a velocity bias ``d h`` in every predicted state.  At the
usual age (h = 20 ms) the loop absorbs it; a lost sample (h = 30, 40 ms) steps it by ``d dt``, the
stiff position loop (implicit super twisting, a gain near 1/dt on the velocity error) turns 2 cm/s
into a 1-2 m/s² command swing, and the followers' references take the leader's swing in.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from companion_helpers import PAPER

from autopilot.companion.control_tick import ControlTick
from autopilot.control.loop import KIND_QUAD, M_N, M_POS, M_VEL
from autopilot.formation_loop import FormationLoop
from autopilot.mission import load_mission

D = np.array([2.2, -1.5, 0.0])  # the disturbance the quads fly in (north, east; vertical 0)
U = np.array([-7.5, 3.0, 0.4])  # their command, D̂ = -d included


def _tick(ages_s: list[float]) -> tuple[ControlTick, FormationLoop]:
    loop = FormationLoop.from_mission(load_mission(PAPER), gains="tuned", rate_hz=100.0)
    n = len(loop.names)
    tick = ControlTick()
    tick.loop = loop
    tick.crafts = [SimpleNamespace(index=i, measurement_age_s=ages_s[i % len(ages_s)])  # type: ignore[misc]
                   for i in range(n)]
    tick.meas, tick._predicted = np.zeros((n, M_N)), np.zeros((n, M_N))
    north, east = loop.position.d_hat_index
    for v in range(n):
        if loop.kind[v] == KIND_QUAD:
            loop.loops.quads.state[loop.kidx[v], north] = -D[0]  # a converged estimate
            loop.loops.quads.state[loop.kidx[v], east] = -D[1]
            loop.cmd_acc[v] = U
        tick.meas[v, M_VEL:M_VEL + 3] = [5.0, -1.0, -1.0]
    return tick, loop


@pytest.mark.parametrize("age_s", [0.02, 0.03, 0.04])  # nominal, one and two lost samples
def test_the_prediction_of_a_quad_is_its_state_under_the_disturbance(age_s) -> None:
    tick, loop = _tick([age_s])
    predicted = tick._predict()
    a = U + D  # what the quad flies over the age (exact for constant u and d)
    for v in np.flatnonzero(loop.kind == KIND_QUAD):
        v_true = tick.meas[v, M_VEL:M_VEL + 3] + a * age_s
        p_true = tick.meas[v, M_POS:M_POS + 3] + tick.meas[v, M_VEL:M_VEL + 3] * age_s + 0.5 * a * age_s**2
        assert np.allclose(predicted[v, M_VEL:M_VEL + 3], v_true, atol=1e-12)
        assert np.allclose(predicted[v, M_POS:M_POS + 3], p_true, atol=1e-12)
    assert np.array_equal(loop.cmd_acc[np.flatnonzero(loop.kind == KIND_QUAD)[0]], U)  # the loop's row untouched


def test_a_lost_sample_does_not_step_the_velocity_error() -> None:
    """The error of the predicted velocity is the same at 20 and 30 ms: nothing for the loop to answer."""
    errors = []
    for age_s in (0.02, 0.03):
        tick, loop = _tick([age_s])
        v = int(np.flatnonzero(loop.kind == KIND_QUAD)[0])
        v_true = tick.meas[v, M_VEL:M_VEL + 3] + (U + D) * age_s
        errors.append(tick._predict()[v, M_VEL:M_VEL + 3] - v_true)
    assert np.abs(errors[1] - errors[0]).max() < 1e-12  # the last-command prediction: d * 10 ms = 2.2 cm/s
