"""The shared sliding-surface / super-twisting piece: fractional powers, guard band, projection."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.control import smc
from autopilot.control.params import PAPER_ATTITUDE, PAPER_POSITION, TUNED_POSITION, AxisGains

ERRORS = st.one_of(
    st.floats(min_value=-1e3, max_value=1e3, allow_nan=False),
    st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 2.2e-308, -2.2e-308, 1e-300]),
)
AXES = [PAPER_POSITION.x, PAPER_POSITION.y, PAPER_POSITION.z, PAPER_POSITION.x.linear(), TUNED_POSITION.x,
        PAPER_ATTITUDE.roll, PAPER_ATTITUDE.yaw]


@given(ERRORS, st.sampled_from([0.25, 0.45, 0.5]))
def test_sig_is_odd_signed_power_and_finite(e, p):
    s = smc.sig(e, p)
    assert math.isfinite(s)
    assert s == pytest.approx(math.copysign(abs(e) ** p, e) if e != 0 else 0.0, rel=1e-12, abs=1e-300)
    assert smc.sig(-e, p) == -s


@given(ERRORS, st.sampled_from([0.25, 0.45, 0.5]), st.sampled_from([1e-3, 0.05, 5.0]))
def test_terminal_term_and_its_slope_are_finite_and_bounded(e, gamma, guard):
    f, df = smc.terminal(e, gamma, guard)
    assert math.isfinite(f) and math.isfinite(df)
    # The slope never exceeds the guard-band bound (3 - gamma)/2 * guard^(gamma - 1).
    assert 0.0 < df <= 0.5 * (3.0 - gamma) * guard ** (gamma - 1.0) * (1 + 1e-12)
    if abs(e) >= guard:
        assert f == pytest.approx(math.copysign(abs(e) ** gamma, e), rel=1e-12)


@pytest.mark.parametrize("gamma", [0.25, 0.45])
def test_terminal_blend_is_c1_at_the_band_edge(gamma):
    guard = 0.1
    inside_f, inside_df = smc.terminal(guard * (1 - 1e-9), gamma, guard)
    outside_f, outside_df = smc.terminal(guard * (1 + 1e-9), gamma, guard)
    assert inside_f == pytest.approx(outside_f, rel=1e-6)
    assert inside_df == pytest.approx(outside_df, rel=1e-6)


@given(st.floats(min_value=-1e3, max_value=1e3, allow_nan=False), st.floats(min_value=0.0, max_value=10.0))
def test_implicit_sqrt_term_solves_the_backward_euler_equation(s, c):
    y = smc.implicit_sqrt_term(s, c)
    x = s - c * y  # the next-step sliding variable
    assert math.isfinite(y)
    assert abs(smc.sig(x, 0.5) - y) <= 1e-7 * (1.0 + abs(y))
    # it is never larger than the explicit term
    assert abs(y) <= abs(smc.sig(s, 0.5)) + 1e-12


def test_implicit_term_tends_to_the_explicit_one_as_dt_vanishes():
    assert smc.implicit_sqrt_term(0.3, 1e-9) == pytest.approx(math.sqrt(0.3), rel=1e-6)


@settings(max_examples=300)
@given(ERRORS, ERRORS, st.floats(min_value=-50, max_value=50), st.sampled_from(range(len(AXES))))
def test_sts_axis_output_is_finite_and_state_stays_bounded(e, e_dot, acc_ref, which):
    gains = AXES[which].pack()
    state = np.zeros(smc.STATE_N)
    for _ in range(5):
        u, s = smc.sts_axis(e, e_dot, acc_ref, state, gains, 1e-3, True)
        assert math.isfinite(u) and math.isfinite(s)
    assert gains[smc.AXIS_D_MIN] <= state[smc.STATE_D_HAT] <= gains[smc.AXIS_D_MAX]
    assert abs(state[smc.STATE_V]) <= gains[smc.AXIS_V_LIMIT]


def test_projection_stops_adaptation_at_the_bounds():
    g = AxisGains(k_e=1, k_ed=1, k_term=0, gamma=0.5, kd_sqrt=0, kd_int=0, zeta=100.0, d_min=-1.0, d_max=2.0).pack()
    state = np.zeros(smc.STATE_N)
    for _ in range(1000):
        smc.sts_axis(-5.0, 0.0, 0.0, state, g, 1e-2, True)  # S < 0 drives D_hat up
    assert state[smc.STATE_D_HAT] == 2.0
    for _ in range(1000):
        smc.sts_axis(5.0, 0.0, 0.0, state, g, 1e-2, True)
    assert state[smc.STATE_D_HAT] == -1.0


def test_adaptive_estimate_converges_to_minus_the_disturbance():
    """Double integrator q'' = u + d with a constant d: D_hat -> -d, error -> 0 (69)."""
    g = TUNED_POSITION.x.pack()
    state = np.zeros(smc.STATE_N)
    q = qd = 0.0
    d = 1.5
    dt = 1e-3
    for _ in range(20000):
        u, _ = smc.sts_axis(q, qd, 0.0, state, g, dt, True)
        qd += (u + d) * dt
        q += qd * dt
    assert abs(q) < 1e-3
    assert state[smc.STATE_D_HAT] + state[smc.STATE_V] == pytest.approx(-d, abs=0.02)


def test_guard_for_slope_sets_the_slope_at_zero():
    axis = PAPER_POSITION.x
    _, slope0 = smc.terminal(0.0, axis.gamma, axis.guard)
    assert axis.k_term * slope0 == pytest.approx(1.0 * axis.k_e, rel=1e-9)


@pytest.mark.parametrize("bad", [{"k_ed": 0.0}, {"gamma": 1.0}, {"guard": 0.0}, {"d_min": 1.0, "d_max": 0.0},
                                 {"kd_sqrt": -1.0}, {"adaptation": "other"}])
def test_axis_gains_reject_ill_formed_values(bad):
    kwargs = {"k_e": 1.0, "k_ed": 1.0, "k_term": 0.0, "gamma": 0.5, "kd_sqrt": 1.0, "kd_int": 1.0} | bad
    with pytest.raises(ValueError):
        AxisGains(**kwargs)
