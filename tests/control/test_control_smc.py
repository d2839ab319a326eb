"""The shared sliding-surface / super-twisting piece: fractional powers, guard band, projection."""

import dataclasses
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


def _constant_disturbance(axis: AxisGains, d: float, seconds: float, dt: float = 1e-3) -> list[tuple[float, ...]]:
    """Double integrator q'' = u + d from rest; (t, D_hat, v, q) once a second and at the end."""
    g = axis.pack()
    state = np.zeros(smc.STATE_N)
    q = qd = 0.0
    out = []
    steps_per_s = round(1.0 / dt)
    for k in range(round(seconds / dt)):
        u, _ = smc.sts_axis(q, qd, 0.0, state, g, dt, True)
        qd += (u + d) * dt
        q += qd * dt
        if (k + 1) % (steps_per_s // 4) == 0:
            out.append(((k + 1) * dt, state[smc.STATE_D_HAT], state[smc.STATE_V], q))
    return out


def test_adaptive_estimate_69_alone_carries_the_disturbance():
    """(69) with the super-twisting terms off: D_hat alone must carry a constant d.

    With twisting off the equivalent control cancels every e' term of S' (terminal or not), so
    S' = -(kd_lin/k_ed) S + D_hat + d and D_hat' = -zeta S / k_ed: a linear loop whose only
    equilibrium is S = 0, D_hat = -d.  The tuned gains (k_ed = 1, kd_lin = 6, zeta = 9) put it at
    (s + 3)^2, so from rest S = d t e^(-3t) and D_hat(t) = -d [1 - (1 + 3t) e^(-3t)]: the bound
    below is that closed form (forward Euler at 1 ms adds < 1 %).  zeta = 0 leaves D_hat = 0 (off
    by 1.5 at 5 s) and a steady error d / (kd_lin 2 k_e) = 4.2 cm (inside the guard band the blend
    doubles the slope of S).  The earlier form of this test checked D_hat + v, which the
    super-twisting integral v alone satisfies: it passed with zeta = 0 (v = -1.498).
    """
    d = 1.5
    axis = dataclasses.replace(TUNED_POSITION.x, twisting=False)
    assert (axis.k_ed, axis.kd_lin, axis.zeta) == (1.0, 6.0, 9.0)  # the poles the closed form assumes
    samples = _constant_disturbance(axis, d, 5.0)
    for t, d_hat, v, _ in samples:
        expected = -d * (1.0 - (1.0 + 3.0 * t) * math.exp(-3.0 * t))
        assert d_hat == pytest.approx(expected, abs=0.01 * d), t
        assert v == 0.0
    _, d_hat, _, q = samples[-1]
    assert abs(d_hat + d) <= 0.01 * d  # 5 s: (1 + 15) e^-15 = 5e-6 of d in continuous time
    assert abs(q) < 1e-3


def test_adaptive_law_45_moves_the_disturbance_from_v_into_d_hat():
    """(45) D_hat' = -zeta q^T eta, q^T = (2 tau2 + tau1^2/2, -tau1/2), eta = (sig(S)^0.5, v).

    Averaged over the sliding regime sig(S)^0.5 -> 0, so D_hat stops only when v -> 0: (45) hands
    the whole of a constant d to D_hat (full tuned law, super twisting on), where (69) leaves most
    of it in v (D_hat = -0.38 of d = 1.5, v = -1.12).  Adaptation off: D_hat = 0, v carries d.
    """
    d = 1.5
    law45 = _constant_disturbance(dataclasses.replace(TUNED_POSITION.x, adaptation="45"), d, 10.0)
    for t, d_hat, v, _ in law45:
        if t >= 5.0:
            assert abs(d_hat + d) <= 0.02 * d, t
            assert abs(v) <= 0.02 * d, t
    assert abs(law45[-1][3]) < 1e-3
    *_, (_, d_hat69, v69, q69) = _constant_disturbance(TUNED_POSITION.x, d, 10.0)
    assert d_hat69 + v69 == pytest.approx(-d, abs=0.02)  # (69): the total compensation is right ...
    assert abs(d_hat69) < 0.5 * d  # ... but v carries most of it
    assert abs(q69) < 1e-3
    off = dataclasses.replace(TUNED_POSITION.x, adaptation="off")
    *_, (_, d_hat_off, v_off, _) = _constant_disturbance(off, d, 10.0)
    assert d_hat_off == 0.0
    assert v_off == pytest.approx(-d, abs=0.02)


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
