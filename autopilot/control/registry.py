"""The position controllers a mission can name: one ``PositionController`` entry each.

An entry says everything the rest of the code needs of a quadrotor position controller: its name
(missions, CLI, metrics.json), its report label, how to pack its gains from a ``GainSet``, the
size of its per-quad state, its compiled step and where (if anywhere) its state holds a
disturbance estimate D̂ and a super-twisting integral v on north and east (logged and plotted).
The companion loop (``loop.companion_step``), the in-process kernel, the mission schema, the
reports and the plots read this registry; adding a controller is one module and one ``register``.

The step contract (``STEP_SIG``), every array 1D C-contiguous float64::

    step(meas_row, ref_row, state_row, gains_row, model_row, limits_row, dt, active, acc_out) -> None

``meas_row``: one ``loop.M_*`` row; ``ref_row``: one ``formation.REF_*`` row; ``state_row``: the
quad's ``state_n`` state entries, advanced by ``dt`` when ``active``; ``gains_row``: what
``pack_gains`` built; ``model_row``, ``limits_row``: the quad's nominal model (``params.QUAD_*``)
and the tilt/thrust limits (``position.LIM_*``) that (48)-(54) will apply to the command, so that a
controller can keep its integrators from winding up while it is saturated
(``position.saturation``); ``acc_out`` (3,): the desired NED acceleration, turned into attitude
and thrust by (48)-(54).  Decorate it with ``position_step`` (numba first-class function).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._jit import ENABLED, jit_signature
from .params import GainSet

STEP_SIG: Any
if ENABLED:
    from numba import types as _types

    _ROW = _types.float64[::1]
    STEP_SIG = _types.void(_ROW, _ROW, _ROW, _ROW, _ROW, _ROW, _types.float64, _types.boolean, _ROW)
else:
    STEP_SIG = None

position_step = jit_signature(STEP_SIG)
"""Decorator of a controller's step: compiled for ``STEP_SIG`` (plain Python without the JIT)."""

NO_INDEX = (-1, -1)


@dataclass(frozen=True)
class PositionController:
    """One position controller (see the module docstring)."""

    name: str  # in missions, on the command line, in metrics.json
    label: str  # in reports and plot legends
    state_n: int  # entries of the per-quad state row
    pack_gains: Callable[[GainSet], np.ndarray]  # gain set -> 1D gains row
    step: Callable[..., None]  # compiled with ``position_step``
    d_hat_index: tuple[int, int] = NO_INDEX  # state entries of D̂ on north, east (-1: no estimate)
    integral_index: tuple[int, int] = NO_INDEX  # state entries of the super-twisting integral v
    # gain set -> why delay compensation (state prediction) must not run with it ("" when it may)
    compensation_refusal: Callable[[GainSet], str] | None = None

    @property
    def has_estimate(self) -> bool:
        """Whether the state holds a disturbance estimate D̂ (reports plot it)."""
        return self.d_hat_index[0] >= 0

    def log_index(self) -> np.ndarray:
        """State entries the kernel logs: D̂ north, east, v north, east (-1: logged as 0)."""
        return np.array([*self.d_hat_index, *self.integral_index], dtype=np.int64)

    def delay_compensation_refused(self, gain_set: GainSet) -> str:
        """One line saying why this controller with ``gain_set`` must not be fed predicted states; "" if it may."""
        return self.compensation_refusal(gain_set) if self.compensation_refusal is not None else ""

    def gains_row(self, gain_set: GainSet) -> np.ndarray:
        return np.ascontiguousarray(self.pack_gains(gain_set), dtype=np.float64).ravel()

    def __deepcopy__(self, memo) -> PositionController:
        return self  # registry entries are immutable and shared


_REGISTRY: dict[str, PositionController] = {}


def register(controller: PositionController) -> PositionController:
    """Add ``controller`` under its name (an existing name is an error)."""
    if controller.name in _REGISTRY:
        raise ValueError(f"a position controller named {controller.name!r} is already registered")
    _REGISTRY[controller.name] = controller
    return controller


def unregister(name: str) -> None:
    """Remove a controller (tests that register their own)."""
    del _REGISTRY[name]


def controller_names() -> tuple[str, ...]:
    """Registered names, in registration order (the built-ins first)."""
    return tuple(_REGISTRY)


def get_controller(name: str) -> PositionController:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown position controller {name!r} (expected one of: "
                         f"{', '.join(controller_names())})") from None


from . import controllers as _builtins  # noqa: E402,F401  (the built-ins register themselves)
