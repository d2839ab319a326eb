"""Formation reference governor (10)-(18), (55)-(58), including a rotating leader heading."""

import math

import numpy as np
import pytest

from autopilot.control.formation import (
    FORM_D_X,
    FORM_D_Y,
    FORM_N,
    FORM_PSI,
    REF_ACC,
    REF_N,
    REF_POS,
    REF_VEL,
    REF_YAW,
    formation_init,
    formation_reference,
    offset_in_leader_frame,
    rigid_slot,
)
from autopilot.control.params import FormationGains

GAINS = FormationGains().pack()


def leader_state(t, yaw_rate):
    """A leader on a circle of radius 4 m at 0.5 rad/s, climbing, with heading turning at yaw_rate."""
    r, w = 4.0, 0.5
    pos = np.array([r * math.cos(w * t), r * math.sin(w * t), -2.0 - 0.2 * t])
    vel = np.array([-r * w * math.sin(w * t), r * w * math.cos(w * t), -0.2])
    acc = np.array([-r * w * w * math.cos(w * t), -r * w * w * math.sin(w * t), 0.0])
    return pos, vel, acc, 0.3 + yaw_rate * t


def run_governor(offset, start_error, yaw_rate, duration=25.0, dt=0.01):
    pos, vel, acc, yaw = leader_state(0.0, yaw_rate)
    c, s = math.cos(yaw), math.sin(yaw)
    d0 = np.array(offset[:2]) + start_error
    follower = pos + np.array([c * d0[0] - s * d0[1], s * d0[0] + c * d0[1], 0.0])
    state = np.zeros(FORM_N)
    formation_init(pos, yaw, follower, yaw, state)
    out = np.zeros(REF_N)
    refs = []
    for k in range(int(duration / dt)):
        t = k * dt
        pos, vel, acc, yaw = leader_state(t, yaw_rate)
        formation_reference(pos, vel, acc, yaw, yaw_rate, 0.0, np.asarray(offset, float), state, GAINS, dt, True, out)
        refs.append((t, pos.copy(), yaw, out.copy()))
    return refs, state


def test_offset_definition_and_its_inverse_agree():
    leader = np.array([3.0, -1.0, -5.0])
    yaw = 0.7
    d = np.array([-2.0, 1.5])
    c, s = math.cos(yaw), math.sin(yaw)
    follower = leader + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], 0.0])  # (18), exact inverse
    out = np.zeros(2)
    offset_in_leader_frame(leader, yaw, follower, out)
    np.testing.assert_allclose(out, d, atol=1e-12)


def test_no_reference_jump_at_start():
    refs, _ = run_governor((-2.0, 2.0, 0.0), np.array([0.8, -0.5]), 0.0, duration=0.02)
    _, pos, yaw, out = refs[0]
    c, s = math.cos(yaw), math.sin(yaw)
    d0 = np.array([-2.0 + 0.8, 2.0 - 0.5])
    expected = pos[:2] + np.array([c * d0[0] - s * d0[1], s * d0[0] + c * d0[1]])
    np.testing.assert_allclose(out[REF_POS:REF_POS + 2], expected, atol=1e-9)


@pytest.mark.parametrize("yaw_rate", [0.0, 0.4, -0.8])
def test_governed_offset_converges_and_the_slot_rotates_with_the_leader(yaw_rate):
    offset = (-2.0, -2.0, 0.0)
    refs, state = run_governor(offset, np.array([1.0, 0.7]), yaw_rate)
    assert abs(state[FORM_D_X] - offset[0]) < 2e-3 and abs(state[FORM_D_Y] - offset[1]) < 2e-3
    _, pos, yaw, out = refs[-1]
    c, s = math.cos(yaw), math.sin(yaw)
    slot = pos[:2] + np.array([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]])
    np.testing.assert_allclose(out[REF_POS:REF_POS + 2], slot, atol=5e-3)
    assert abs((out[REF_YAW] - yaw + math.pi) % (2 * math.pi) - math.pi) < 1e-2


@pytest.mark.parametrize("yaw_rate", [0.0, 0.5])
def test_reference_velocity_and_acceleration_are_the_derivatives_of_the_reference(yaw_rate):
    refs, _ = run_governor((-2.0, 1.0, 0.0), np.array([0.5, 0.5]), yaw_rate, duration=30.0)
    t = np.array([r[0] for r in refs])
    p = np.array([r[3][REF_POS:REF_POS + 3] for r in refs])
    v = np.array([r[3][REF_VEL:REF_VEL + 3] for r in refs])
    a = np.array([r[3][REF_ACC:REF_ACC + 3] for r in refs])
    dt = t[1] - t[0]
    v_fd = (p[2:] - p[:-2]) / (2 * dt)
    assert np.max(np.abs(v_fd - v[1:-1])) < 0.05  # consistent during the transient too (Euler step)
    late = t[1:-1] > 20.0  # the governed offset is settled: (18)'s exact second derivative ...
    a_fd = (v[2:] - v[:-2]) / (2 * dt)
    # ... up to (58)'s switching term, whose rate eta2 sgn(S) the acceleration reference omits.
    eta2 = max(FormationGains().eta2[:2])
    assert np.max(np.abs(a_fd[late] - a[1:-1][late])) < 3 * eta2


@pytest.mark.parametrize("yaw_rate, yaw_acc", [(0.0, 0.0), (0.4, -0.3)])
def test_rigid_slot_is_the_governors_steady_state(yaw_rate, yaw_acc):
    """``rigid_slot`` (the one slot-geometry home) and (18) with ``d_r = d^d`` give the same slot."""
    pos, _, acc, yaw = leader_state(1.3, yaw_rate)
    offset = np.array([-2.0, 1.5, 0.5])
    state = np.zeros(FORM_N)
    state[FORM_D_X], state[FORM_D_Y] = offset[0], offset[1]
    state[FORM_PSI] = yaw  # the follower heads as the leader
    out = np.zeros(REF_N)
    # A leader at rest in its own frame (no body velocity) keeps the governed offset still: d' = 0.
    formation_reference(pos, np.zeros(3), acc, yaw, yaw_rate, yaw_acc, offset, state, GAINS, 0.01, False, out)
    slot_pos, slot_vel, slot_acc = rigid_slot(pos, np.zeros(3), acc, yaw, yaw_rate, yaw_acc, tuple(offset))
    np.testing.assert_allclose(out[REF_POS:REF_POS + 3], slot_pos, atol=1e-12)
    np.testing.assert_allclose(out[REF_VEL:REF_VEL + 3], slot_vel, atol=1e-12)
    np.testing.assert_allclose(out[REF_ACC:REF_ACC + 3], slot_acc, atol=1e-12)


def test_rigid_slot_by_hand_and_over_a_series():
    """A leader heading east (yaw 90 deg): forward is east, right is south."""
    pos, vel, acc = rigid_slot((1.0, 2.0, -3.0), (0.5, 0.0, 0.1), (0.0, 0.0, 0.0), math.pi / 2, 0.2, 0.1,
                               (2.0, 1.0, 0.5))
    # R d = (-1, 2) (north, east); J R d = (-2, -1).
    np.testing.assert_allclose(pos, [1.0 - 1.0, 2.0 + 2.0, -2.5], atol=1e-12)
    np.testing.assert_allclose(vel, [0.5 + 0.2 * -2.0, 0.2 * -1.0, 0.1], atol=1e-12)
    np.testing.assert_allclose(acc, [0.1 * -2.0 - 0.04 * -1.0, 0.1 * -1.0 - 0.04 * 2.0, 0.0], atol=1e-12)
    yaw = np.array([0.0, math.pi / 2])
    series = rigid_slot(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), yaw, np.zeros(2), np.zeros(2),
                        (2.0, 1.0, 0.5))
    np.testing.assert_allclose(series[0], [[2.0, 1.0, 0.5], [-1.0, 2.0, 0.5]], atol=1e-12)
