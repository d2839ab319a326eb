"""The built-in position controllers: ANSTS-SMC, AST-SMC and the PID cascade, as registry entries.

Each step adapts a law to the registry's contract (``registry.STEP_SIG``): flat state and gains
rows are reshaped to the law's (3, ...) per-axis layout.  ANSTS-SMC is (40)-(45) with (31)-(35)
on altitude; AST-SMC is the same law on linear surfaces (the gains without their terminal term);
the PID cascade is the PX4-style baseline (``pid.pid_cascade``).
"""

from __future__ import annotations

import numpy as np

from . import registry
from .formation import REF_ACC, REF_POS, REF_VEL
from .loop import M_POS, M_VEL
from .params import GainSet
from .pid import pid_cascade_limited
from .position import position_smc
from .smc import AXIS_N, STATE_D_HAT, STATE_N, STATE_V

PID_STATE_N = 2  # per axis: velocity-error integral, previous error


@registry.position_step
def smc_step(meas, ref, state, gains, model, limits, dt, active, acc_out):
    """(42), (34) on every axis; ``state``: 3 x [v, D_hat], ``gains``: 3 packed axes."""
    position_smc(meas[M_POS:M_POS + 3], meas[M_VEL:M_VEL + 3], ref[REF_POS:REF_POS + 3], ref[REF_VEL:REF_VEL + 3],
                 ref[REF_ACC:REF_ACC + 3], state.reshape((3, STATE_N)), gains.reshape((3, AXIS_N)), model, limits,
                 dt, active, acc_out)


@registry.position_step
def pid_step(meas, ref, state, gains, model, limits, dt, active, acc_out):
    """Position P -> velocity PID; ``state``: 3 x [integral, previous error]."""
    pid_cascade_limited(meas[M_POS:M_POS + 3], meas[M_VEL:M_VEL + 3], ref[REF_POS:REF_POS + 3],
                        ref[REF_VEL:REF_VEL + 3], ref[REF_ACC:REF_ACC + 3], state.reshape((3, PID_STATE_N)), gains,
                        model, limits, dt, active, acc_out)


def _ansts_gains(gain_set: GainSet) -> np.ndarray:
    return gain_set.position.pack().ravel()


def _ast_gains(gain_set: GainSet) -> np.ndarray:
    return gain_set.position.linear().pack().ravel()


def _pid_gains(gain_set: GainSet) -> np.ndarray:
    return gain_set.pid.pack()


def _pid_compensation_refusal(gain_set: GainSet) -> str:
    """The cascade's D term differentiates the velocity error; fed the predicted velocity v + a h
    (``loop.predict_measurements``) it differentiates its own last command: a feedback of gain
    ``xy_vel_d h / dt`` on the command's increments (4 at 1 kHz and 20 ms, 0.4 at 100 Hz and 20 ms),
    which diverges once it exceeds about (1 - xy_vel_p h) / 2 (docs/control.md, "Delay compensation")."""
    pid = gain_set.pid
    if pid.xy_vel_d > 0.0 or pid.z_vel_d > 0.0:
        return ("delay compensation is refused for the PID cascade with a D term (xy_vel_d, z_vel_d > 0): it "
                "differentiates the predicted velocity and diverges; set [gains.pid] xy_vel_d = 0 and z_vel_d = 0, "
                "or run without compensation")
    return ""


_SMC_D_HAT = (0 * STATE_N + STATE_D_HAT, 1 * STATE_N + STATE_D_HAT)  # north, east axes of the flat state
_SMC_V = (0 * STATE_N + STATE_V, 1 * STATE_N + STATE_V)

ANSTS = registry.register(registry.PositionController(
    name="ansts", label="ANSTS-SMC", state_n=3 * STATE_N, pack_gains=_ansts_gains, step=smc_step,
    d_hat_index=_SMC_D_HAT, integral_index=_SMC_V))
AST = registry.register(registry.PositionController(
    name="ast", label="AST-SMC", state_n=3 * STATE_N, pack_gains=_ast_gains, step=smc_step,
    d_hat_index=_SMC_D_HAT, integral_index=_SMC_V))
PID = registry.register(registry.PositionController(
    name="pid", label="PID cascade", state_n=3 * PID_STATE_N, pack_gains=_pid_gains, step=pid_step,
    compensation_refusal=_pid_compensation_refusal))
