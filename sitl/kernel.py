"""The in-process simulation kernel: plant + onboard loops at 1 kHz, companion loops at its rate.

One JIT-compiled loop advances every vehicle of a scenario by a chunk of physics steps.  Per
physics step: the quadrotors' onboard attitude SMC runs on their true state with the (delayed)
attitude/thrust setpoint, the mixer saturates, RK4 integrates; rovers integrate (70)-(71) with
their (delayed) reference inputs (``sitl.plant``, the step the SITL's vehicle model runs too).
Every ``ctrl_every`` steps the companion's loops run on the (delayed) measured state
(``autopilot.control.loop.companion_step``, the same code the MAVLink companion runs; the position
controller's step is passed in, see ``autopilot.control.registry``).
Setpoints are held (zero-order hold) and delivered ``delay_steps`` later; measurements are
``delay_steps`` old.  Vehicles are ordered so a leader's index is below its followers'.

Everything lives in preallocated arrays (``KernelArrays``); the kernel allocates nothing per step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from autopilot.control._jit import jit
from autopilot.control.formation import REF_ACC, REF_POS, REF_VEL
from autopilot.control.loop import (
    KIND_QUAD,
    M_EUL,
    M_N,
    M_POS,
    M_RATE,
    M_SPEED,
    M_VEL,
    SP_N,
    SP_PITCH,
    SP_ROLL,
    SP_ROVER_SPEED,
    SP_ROVER_YAW_RATE,
    SP_THRUST,
    SP_YAW,
    companion_step,
    predict_measurements,
)
from autopilot.control.ugv import UGV_POINT_OFFSET

from .estimator import E_INIT, EP_N, EP_ON, estimate_view, position_sigma
from .physics import ACT_N, Q_EUL, Q_N, Q_POS, Q_RATE, Q_VEL, R_HEADING, R_N, R_SPEED, R_X, R_Y, R_YAW_RATE
from .plant import quad_onboard_step, rover_onboard_step
from .sensed import sensed_onboard_step

# Log vector.
L_POS = 0
L_VEL = 3
L_EUL = 6
L_REF_POS = 9
L_REF_VEL = 12
L_SP = 15  # SP_N entries
L_D_HAT = L_SP + SP_N  # x, y
L_DIST = L_D_HAT + 2  # x, y
L_ST_V = L_DIST + 2  # x, y: the super-twisting integral v (with D_hat, the total compensation)
L_EST_POS = L_ST_V + 2  # 3: what the loops saw: the estimate (the truth without an estimator)
L_EST_VEL = L_EST_POS + 3
L_EST_EUL = L_EST_VEL + 3
L_EST_SIGMA = L_EST_EUL + 3  # 3: the estimator's position standard deviations (0 without)
L_N = L_EST_SIGMA + 3

# Attitude SMC integrators of a quad resting on the ground (sitl.plant): frozen, as on the SITL.
FREEZE_ON_GROUND = True


@jit
def _measure(kind, kidx, quad_x, rover_x, rover_params, out, est_params=None, est=None):
    """What the companion measures: a quad's estimate when it has a running estimator, else the truth."""
    if (est is not None and kind == KIND_QUAD and kidx < est.shape[0] and est_params[kidx, EP_ON] > 0.0
            and est[kidx, E_INIT] > 0.0):
        estimate_view(est[kidx], out)
        out[M_SPEED] = 0.0
        return
    _truth(kind, kidx, quad_x, rover_x, rover_params, out)


@jit
def _truth(kind, kidx, quad_x, rover_x, rover_params, out):
    if kind == KIND_QUAD:
        x = quad_x[kidx]
        for i in range(3):
            out[M_POS + i] = x[Q_POS + i]
            out[M_VEL + i] = x[Q_VEL + i]
            out[M_EUL + i] = x[Q_EUL + i]
            out[M_RATE + i] = x[Q_RATE + i]
        out[M_SPEED] = 0.0
    else:
        x = rover_x[kidx]
        h = x[R_HEADING]
        a = rover_params[kidx, UGV_POINT_OFFSET]
        out[M_POS + 0] = x[R_X]
        out[M_POS + 1] = x[R_Y]
        out[M_POS + 2] = 0.0
        c = np.cos(h)
        s = np.sin(h)
        out[M_VEL + 0] = x[R_SPEED] * c - a * x[R_YAW_RATE] * s  # (70)
        out[M_VEL + 1] = x[R_SPEED] * s + a * x[R_YAW_RATE] * c
        out[M_VEL + 2] = 0.0
        out[M_EUL + 0] = 0.0
        out[M_EUL + 1] = 0.0
        out[M_EUL + 2] = h
        out[M_RATE + 0] = 0.0
        out[M_RATE + 1] = 0.0
        out[M_RATE + 2] = x[R_YAW_RATE]
        out[M_SPEED] = x[R_SPEED]


class KernelTiming(NamedTuple):
    dt: float  # physics step, s
    ctrl_every: int  # physics steps per companion loop step
    delay_steps: int  # link delay of measurements and setpoints
    log_every: int  # physics steps per log row
    predict_horizon: float  # delay compensation horizon, s (0: none)


class PlantArrays(NamedTuple):
    """True states, plant models, disturbances and the onboard loops' arrays."""

    quad_x: np.ndarray
    quad_plant: np.ndarray
    quad_dist: np.ndarray  # (n_quads, n_steps, 3)
    quad_ground: np.ndarray
    att_gains: np.ndarray
    att_state: np.ndarray
    rover_x: np.ndarray
    rover_plant: np.ndarray
    rover_dist: np.ndarray
    act: np.ndarray
    work: np.ndarray
    sens_params: np.ndarray  # (n_quads, sensors.SP_N): sitl.sensors (zeros: no sensors)
    sens: np.ndarray  # (n_quads, sensors.SS_N)
    est_params: np.ndarray  # (n_quads, estimator.EP_N): EP_ON 0: the quad flies on its truth
    est: np.ndarray  # (n_quads, estimator.E_N)


class LinkArrays(NamedTuple):
    """Delay lines, the log and scratch rows (``KernelArrays``)."""

    meas_hist: np.ndarray
    predicted: np.ndarray
    sp_hist: np.ndarray
    log: np.ndarray
    log_index: np.ndarray  # controller state entries logged as D_hat x, y and v x, y (-1: 0)
    scratch: np.ndarray


@jit
def advance_vehicles(step, dt, kind, kidx, sp, quad_x, quad_plant, quad_nominal, quad_dist, quad_ground, att_gains,
                     att_state, rover_x, rover_plant, rover_dist, act, work, scratch):
    """Step 4 of ``run_chunk``: every vehicle's onboard loops and physics at physics step ``step``.

    ``sp`` (n_vehicles, SP_N): the setpoints arriving now.  Quads run ``sitl.plant.quad_onboard_step``
    on their attitude/thrust setpoint (no rate feed-forward), rovers ``rover_onboard_step``.
    No quad has sensors here (``advance_sensed_vehicles``, which ``run_chunk`` calls).
    """
    none = np.zeros((0, EP_N))  # (allocates: for the tests that step vehicles one by one)
    advance_sensed_vehicles(step, dt, kind, kidx, sp, quad_x, quad_plant, quad_nominal, quad_dist, quad_ground,
                            att_gains, att_state, rover_x, rover_plant, rover_dist, act, work, scratch, none, none,
                            none, none)


@jit
def advance_sensed_vehicles(step, dt, kind, kidx, sp, quad_x, quad_plant, quad_nominal, quad_dist, quad_ground,
                            att_gains, att_state, rover_x, rover_plant, rover_dist, act, work, scratch, sens_params,
                            sens, est_params, est):
    """``advance_vehicles``; a quad with an estimator (``est_params[q, EP_ON]``) flies on it (``sitl.sensed``)."""
    sp_rate = scratch[1, 0:3]
    sp_eul = scratch[2, 0:3]
    moment = scratch[3, 0:3]
    dist_r = scratch[4, 0:3]
    sp_acc = scratch[0, 0:3]
    for i in range(3):
        sp_rate[i] = 0.0
    for v in range(kind.shape[0]):
        if kind[v] == KIND_QUAD:
            q = kidx[v]
            sp_eul[0] = sp[v, SP_ROLL]
            sp_eul[1] = sp[v, SP_PITCH]
            sp_eul[2] = sp[v, SP_YAW]
            if q < est_params.shape[0] and est_params[q, EP_ON] > 0.0:
                sensed_onboard_step(step, quad_x[q], act[q], quad_plant[q], quad_nominal[q], quad_dist[q, step],
                                    quad_ground[q], sp_eul, sp_rate, sp[v, SP_THRUST], True, att_gains[q],
                                    att_state[q], dt, FREEZE_ON_GROUND, sp_acc, moment, work, sens_params[q], sens[q],
                                    est_params[q], est[q])
            else:
                quad_onboard_step(quad_x[q], act[q], quad_plant[q], quad_nominal[q], quad_dist[q, step],
                                  quad_ground[q], sp_eul, sp_rate, sp[v, SP_THRUST], True, att_gains[q], att_state[q],
                                  dt, FREEZE_ON_GROUND, sp_acc, moment, work)
        else:
            r = kidx[v]
            for i in range(3):
                dist_r[i] = rover_dist[r, step, i]
            rover_onboard_step(rover_x[r], sp[v, SP_ROVER_SPEED], sp[v, SP_ROVER_YAW_RATE], rover_plant[r], dist_r,
                               dt, work)


@jit
def _state_entry(row, j):
    """``row[j]``, or 0 for ``j < 0`` (a controller without that entry)."""
    return row[j] if j >= 0 else 0.0


@jit
def run_chunk(step0, n_steps, timing, position_step, loops, plant, link):
    """Advance the scenario from physics step ``step0`` by ``n_steps`` (see module docstring).

    ``position_step``: the quads' controller step; ``loops``: the companion's
    ``autopilot.control.loop.CompanionLoops``; ``plant``: ``PlantArrays``; ``link``: ``LinkArrays``.
    """
    dt, ctrl_every, delay_steps, log_every, predict_horizon = timing
    kind, kidx = loops.fleet.kind, loops.fleet.kidx
    quad_nominal, ctrl_state, rover_params = loops.quads.nominal, loops.quads.state, loops.rovers.params
    cur_ref, cmd_acc, sp_now = loops.out.cur_ref, loops.out.cmd_acc, loops.out.sp
    quad_x, quad_plant, quad_dist, quad_ground = plant.quad_x, plant.quad_plant, plant.quad_dist, plant.quad_ground
    att_gains, att_state, act, work = plant.att_gains, plant.att_state, plant.act, plant.work
    rover_x, rover_plant, rover_dist = plant.rover_x, plant.rover_plant, plant.rover_dist
    sens_params, sens, est_params, est = plant.sens_params, plant.sens, plant.est_params, plant.est
    meas_hist, predicted, sp_hist, log, log_index, scratch = link
    n_v = kind.shape[0]
    hist_len = meas_hist.shape[1]
    for step in range(step0, step0 + n_steps):
        slot = step % hist_len
        # 1. measurements enter the link
        for v in range(n_v):
            _measure(kind[v], kidx[v], quad_x, rover_x, rover_params, meas_hist[v, slot], est_params, est)
        # 2. companion loops on measurements delay_steps old
        if step % ctrl_every == 0:
            old = (step - delay_steps) % hist_len if step >= delay_steps else 0
            if predict_horizon > 0.0:
                predict_measurements(meas_hist[:, old], cmd_acc, predict_horizon, predicted)
                meas = predicted
            else:
                meas = meas_hist[:, old]
            companion_step(step // ctrl_every, ctrl_every * dt, position_step, loops, meas)
        # 3. setpoints enter the link (zero-order hold) and leave it delay_steps later
        for v in range(n_v):
            for i in range(SP_N):
                sp_hist[v, slot, i] = sp_now[v, i]
        arrive = (step - delay_steps) % hist_len if step >= delay_steps else 0
        # 4. vehicles: onboard loops and physics
        advance_sensed_vehicles(step, dt, kind, kidx, sp_hist[:, arrive], quad_x, quad_plant, quad_nominal,
                                quad_dist, quad_ground, att_gains, att_state, rover_x, rover_plant, rover_dist, act,
                                work, scratch, sens_params, sens, est_params, est)
        # 5. log after the step (time (step + 1) * dt)
        if (step + 1) % log_every == 0:
            row = (step + 1) // log_every
            if row < log.shape[0]:
                for v in range(n_v):
                    lg = log[row, v]
                    _truth(kind[v], kidx[v], quad_x, rover_x, rover_params, scratch[7])
                    # The reference was computed at the last loop time; carry it to the log time
                    # with its own derivatives so errors compare like with like.
                    age = (step + 1 - (step // ctrl_every) * ctrl_every) * dt
                    for i in range(3):
                        lg[L_POS + i] = scratch[7, M_POS + i]
                        lg[L_VEL + i] = scratch[7, M_VEL + i]
                        lg[L_EUL + i] = scratch[7, M_EUL + i]
                        lg[L_REF_POS + i] = (cur_ref[v, REF_POS + i] + cur_ref[v, REF_VEL + i] * age
                                             + 0.5 * cur_ref[v, REF_ACC + i] * age * age)
                        lg[L_REF_VEL + i] = cur_ref[v, REF_VEL + i] + cur_ref[v, REF_ACC + i] * age
                    for i in range(SP_N):
                        lg[L_SP + i] = sp_now[v, i]
                    _log_estimate(kind[v], kidx[v], quad_x, rover_x, rover_params, est_params, est, scratch[6], lg)
                    if kind[v] == KIND_QUAD:
                        q = kidx[v]
                        lg[L_D_HAT + 0] = _state_entry(ctrl_state[q], log_index[0])
                        lg[L_D_HAT + 1] = _state_entry(ctrl_state[q], log_index[1])
                        lg[L_ST_V + 0] = _state_entry(ctrl_state[q], log_index[2])
                        lg[L_ST_V + 1] = _state_entry(ctrl_state[q], log_index[3])
                        lg[L_DIST + 0] = quad_dist[q, min(step, quad_dist.shape[1] - 1), 0]
                        lg[L_DIST + 1] = quad_dist[q, min(step, quad_dist.shape[1] - 1), 1]


@jit
def _log_estimate(kind, kidx, quad_x, rover_x, rover_params, est_params, est, tmp, lg):
    """The estimate (what the loops see) and its position sigma into a log row."""
    _measure(kind, kidx, quad_x, rover_x, rover_params, tmp, est_params, est)
    for i in range(3):
        lg[L_EST_POS + i] = tmp[M_POS + i]
        lg[L_EST_VEL + i] = tmp[M_VEL + i]
        lg[L_EST_EUL + i] = tmp[M_EUL + i]
        lg[L_EST_SIGMA + i] = 0.0
    if kind == KIND_QUAD and kidx < est.shape[0] and est_params[kidx, EP_ON] > 0.0 and est[kidx, E_INIT] > 0.0:
        position_sigma(est[kidx], lg[L_EST_SIGMA:L_EST_SIGMA + 3])


class KernelArrays:
    """Preallocated arrays of one scenario, built by ``autopilot.inprocess``."""

    def __init__(self, n_quads: int, n_rovers: int, n_vehicles: int, hist_len: int, n_log: int,
                 quad_state_n: int = Q_N):
        self.quad_x = np.zeros((n_quads, quad_state_n))  # Q_N, or sitl.rigid_body.X_N (realistic)
        self.rover_x = np.zeros((n_rovers, R_N))
        self.meas_hist = np.zeros((n_vehicles, hist_len, M_N))
        self.predicted = np.zeros((n_vehicles, M_N))
        self.sp_hist = np.zeros((n_vehicles, hist_len, SP_N))
        self.log = np.zeros((n_log, n_vehicles, L_N))
        self.act = np.zeros((max(n_quads, 1), ACT_N))
        self.work = np.zeros((5, max(Q_N, R_N)))
        self.scratch = np.zeros((8, M_N))
