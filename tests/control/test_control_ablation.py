"""Ablation switches of the SMC axis (``terminal``, ``twisting``, ``adaptation``, projection (47)):
each changes the law when it is set and nothing when it is left at its default."""

import dataclasses
import math

import numpy as np
import pytest

from autopilot.control import smc
from autopilot.control.controllers import ANSTS
from autopilot.control.params import GAIN_SETS, TUNED_POSITION, AxisGains
from autopilot.mission import load_mission

TUNED = TUNED_POSITION.x  # guard band 0.39 m


def _trajectory(axis: AxisGains, e0: float, seconds: float = 3.0, d: float = 0.0, dt: float = 1e-3) -> np.ndarray:
    """Double integrator q'' = u + d from q = e0 at rest; rows (q, D_hat, v) every step."""
    g = axis.pack()
    state = np.zeros(smc.STATE_N)
    q, qd = e0, 0.0
    out = np.zeros((round(seconds / dt), 3))
    for k in range(out.shape[0]):
        u, _ = smc.sts_axis(q, qd, 0.0, state, g, dt, True)
        qd += (u + d) * dt
        q += qd * dt
        out[k] = q, state[smc.STATE_D_HAT], state[smc.STATE_V]
    return out


def test_defaults_pack_the_switches_on():
    g = TUNED.pack()
    assert g[smc.AXIS_TERMINAL] == 1.0 and g[smc.AXIS_TWISTING] == 1.0
    assert g[smc.AXIS_ADAPT_LAW] == smc.ADAPT_SLIDING


def test_terminal_off_is_the_linear_surface_with_the_same_k_e():
    """From 3 m (outside the 0.39 m guard band) the terminal term changes the trajectory; off, it is
    the linear surface (k_term = 0) exactly."""
    assert TUNED.guard < 3.0
    terminal = _trajectory(TUNED, 3.0)
    off = _trajectory(dataclasses.replace(TUNED, terminal=False), 3.0)
    linear = _trajectory(TUNED.linear(), 3.0)
    assert np.array_equal(off, linear)
    assert np.max(np.abs(off[:, 0] - terminal[:, 0])) > 0.1


def test_terminal_switch_changes_u_by_the_terminal_terms():
    e, e_dot = 0.8, -0.3
    on = smc.sts_axis(e, e_dot, 0.0, np.zeros(2), TUNED.pack(), 1e-3, False)
    off = smc.sts_axis(e, e_dot, 0.0, np.zeros(2), dataclasses.replace(TUNED, terminal=False).pack(), 1e-3, False)
    f, _ = smc.terminal(e, TUNED.gamma, TUNED.guard)
    assert on[1] - off[1] == pytest.approx(TUNED.k_term * f, rel=1e-12)  # S differs by k_t sig(e)^gamma
    assert on[0] != off[0]


def test_twisting_off_drops_sqrt_term_and_integral():
    axis = dataclasses.replace(TUNED, implicit=False)
    e, e_dot = 0.2, 0.1
    on_state, off_state = np.array([0.3, 0.0]), np.array([0.3, 0.0])
    u_on, s = smc.sts_axis(e, e_dot, 0.0, on_state, axis.pack(), 1e-3, True)
    u_off, _ = smc.sts_axis(e, e_dot, 0.0, off_state, dataclasses.replace(axis, twisting=False).pack(), 1e-3, True)
    assert u_on - u_off == pytest.approx(-(axis.kd_sqrt / axis.k_ed) * math.sqrt(s) + 0.3, rel=1e-12)
    assert off_state[smc.STATE_V] == 0.3  # the integral is not advanced
    assert on_state[smc.STATE_V] != 0.3
    traj = _trajectory(dataclasses.replace(TUNED, twisting=False), 1.0, d=1.0)
    assert np.all(traj[:, 2] == 0.0)


def test_adaptation_off_keeps_d_hat_at_zero_whatever_zeta():
    traj = _trajectory(dataclasses.replace(TUNED, adaptation="off"), 1.0, d=1.5)
    assert TUNED.zeta > 0.0
    assert np.all(traj[:, 1] == 0.0)
    assert np.max(np.abs(_trajectory(TUNED, 1.0, d=1.5)[:, 1])) > 0.1  # on, it moves


def test_adaptation_45_differs_from_69():
    traj45 = _trajectory(dataclasses.replace(TUNED, adaptation="45"), 0.0, d=1.5)
    traj69 = _trajectory(TUNED, 0.0, d=1.5)
    assert traj45[-1, 1] == pytest.approx(-1.5, abs=0.05)
    assert abs(traj69[-1, 1]) < 0.75


def test_projection_bounds_from_the_gains_hold_d_hat():
    """(47) with a configured band: a constant d = 1.5 asks D_hat for -1.5; d_min = -0.5 stops it."""
    axis = dataclasses.replace(TUNED, adaptation="45", d_min=-0.5, d_max=0.5)
    traj = _trajectory(axis, 0.0, seconds=5.0, d=1.5)
    assert traj[:, 1].min() == -0.5
    assert traj[-1, 1] == -0.5
    assert abs(traj[-1, 0]) < 1e-3  # v carries the rest


def test_mission_gains_table_reaches_the_packed_controller_row(tmp_path):
    mission_file = tmp_path / "m.toml"
    mission_file.write_text(
        'name = "ablation"\nduration_s = 5.0\n\n[[vehicles]]\nname = "leader"\ntype = "quad"\n\n'
        '[gains.position.x]\nterminal = false\ntwisting = false\nadaptation = "45"\nd_min = -2.0\nd_max = 3.0\n'
        '[gains.position.y]\nadaptation = "off"\n',
        encoding="utf-8",
    )
    mission = load_mission(mission_file)
    row = ANSTS.gains_row(mission.gain_set("tuned")).reshape(3, smc.AXIS_N)
    x, y, z = row
    assert (x[smc.AXIS_TERMINAL], x[smc.AXIS_TWISTING], x[smc.AXIS_ADAPT_LAW]) == (0.0, 0.0, smc.ADAPT_LYAPUNOV)
    assert (x[smc.AXIS_D_MIN], x[smc.AXIS_D_MAX]) == (-2.0, 3.0)
    assert y[smc.AXIS_ADAPT_LAW] == smc.ADAPT_OFF and y[smc.AXIS_TERMINAL] == 1.0
    assert np.array_equal(z, GAIN_SETS["tuned"].position.z.pack())


def test_mission_rejects_an_unknown_adaptation(tmp_path):
    mission_file = tmp_path / "m.toml"
    mission_file.write_text(
        'name = "a"\nduration_s = 5.0\n\n[[vehicles]]\nname = "leader"\ntype = "quad"\n\n'
        '[gains.position.x]\nadaptation = "sliding"\n',
        encoding="utf-8",
    )
    with pytest.raises(Exception, match="adaptation"):
        load_mission(mission_file)
