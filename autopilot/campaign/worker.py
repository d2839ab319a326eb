"""What a Dask worker runs: rows through the in-process simulator, each turned into one flat record.

``run_batch(tasks)`` runs its rows one after the other in the worker's process, through
``autopilot.simulate.run_simulation`` -- the very function `formation simulate` calls -- so a row's
figures are those its printed command gives.  The compiled kernel is loaded once per worker process
(numba's on-disk cache under ``$MAVFORMATION_CACHE``) and reused by every later row.  A row that
fails -- a mission the loader refuses, an exception, non-finite states, a run that does not come
back within ``fail_final_error_m`` -- is a record with ``failure = True`` and its ``reason``, never an
exception out of the task.

Record columns (SI units; the summary prints mm): ``row``, ``digest``, ``family``, ``controller``,
``gains``, ``seed``, ``failure``, ``reason``, ``wall_s``, ``overrides`` (JSON), the worst quad -- the
vehicles the position controller under test flies; a rover's own controller is the same in every row --
(``max_xy_error_after_onset_m``, ``rms_xy_m``, ``final_xy_error_m``, ``settling_time_s``,
``tilt_cmd_variation_per_s``, ``thrust_variation_per_s``), ``formation_rms_offset_m``, and
``<vehicle>.<metric>`` for each vehicle.
"""

from __future__ import annotations

import io
import json
import math
import time
from dataclasses import dataclass
from typing import Any

from rich.console import Console

from .overrides import mission_from_table
from .rows import Row
from .spec import split_simulate

VEHICLE_METRICS = (
    "max_xy_error_after_onset_m",
    "rms_xy_m",
    "final_xy_error_m",
    "settling_time_s",
    "tilt_cmd_variation_per_s",
    "thrust_variation_per_s",
)


@dataclass(frozen=True)
class Task:
    row: Row
    table: dict[str, Any]  # the scenario's mission table (before the row's overrides)
    fail_final_error_m: float


def _num(x: Any) -> float:
    return float("nan") if x is None else float(x)


def _vehicle(v: dict[str, Any]) -> dict[str, float]:
    rx, ry = _num(v["rms_error_m"]["x"]), _num(v["rms_error_m"]["y"])
    return {
        "max_xy_error_after_onset_m": _num(v["max_xy_error_after_disturbance_m"]),
        "rms_xy_m": math.hypot(rx, ry),
        "final_xy_error_m": _num(v["final_xy_error_m"]),
        "settling_time_s": math.inf if v["settling_time_s"] is None else float(v["settling_time_s"]),
        "tilt_cmd_variation_per_s": _num(v["tilt_cmd_total_variation_per_s"]),
        "thrust_variation_per_s": _num(v["thrust_total_variation_per_s"]),
    }


def flatten_metrics(metrics: dict[str, Any], quads: set[str] | None = None) -> dict[str, float]:
    """One controller's metrics (autopilot.metrics) as flat columns: the worst of the ``quads`` (the vehicles
    the position controller flies; None or none of them: every vehicle), then each vehicle's own."""
    per = {name: _vehicle(v) for name, v in metrics["vehicles"].items()}
    pooled = [m for name, m in per.items() if name in quads] if quads else []
    pooled = pooled or list(per.values())
    out: dict[str, float] = {}
    for key in VEHICLE_METRICS:
        values = [m[key] for m in pooled]
        out[key] = float("nan") if any(math.isnan(x) for x in values) else max(values)
    out["formation_rms_offset_m"] = _num(metrics["formation"]["rms_offset_error_m"])
    for name, m in per.items():
        out.update({f"{name}.{k}": x for k, x in m.items()})
    return out


def _failure(flat: dict[str, float], limit_m: float) -> str:
    """Why the run failed, or "" if it did not."""
    errors = {k: v for k, v in flat.items() if k.endswith((".final_xy_error_m", ".rms_xy_m"))}
    bad = [k.split(".")[0] for k, v in errors.items() if not math.isfinite(v)]
    if bad:
        return f"diverged: non-finite state of {bad[0]}"
    worst = max((v, k.split(".")[0]) for k, v in errors.items() if k.endswith(".final_xy_error_m"))
    if worst[0] > limit_m:
        return (
            f"did not recover: {worst[1]} ends {worst[0] * 1000:.0f} mm off its reference (limit {limit_m * 1000:.0f})"
        )
    return ""


def run_task(task: Task) -> dict[str, Any]:
    """One row as a record (see the module docstring)."""
    from autopilot.simulate import run_simulation  # heavy: imported in the worker, not by the client

    row = task.row
    record: dict[str, Any] = {
        "row": row.row_id,
        "digest": row.digest,
        "family": row.family,
        "controller": row.controller or "",
        "gains": "",
        "seed": -1,
        "failure": True,
        "reason": "",
        "wall_s": 0.0,
        "overrides": json.dumps(row.overrides),
    }
    wall0 = time.perf_counter()
    try:
        mission_keys, options = split_simulate(row.overrides)
        mission = mission_from_table(task.table, mission_keys, row.mission)
        controller = mission.resolve_controller(row.controller)
        gains = mission.resolve_gains("simulate")
        record.update(controller=controller, gains=gains, seed=mission.seed)
        delay_ms = float(options.get("delay_ms", 0.0))
        results, runs, _ = run_simulation(
            mission,
            [controller],
            gains=gains,
            rate_hz=mission.resolve_rate_hz("simulate"),
            delay_ms=delay_ms,
            seed=None,
            console=Console(file=io.StringIO()),
            show_progress=False,
            compensate_delay=bool(options.get("compensate_delay")),
        )
        flat = flatten_metrics(results[controller], {tr.name for tr in runs[controller] if tr.kind == "quad"})
        record.update(flat)
        reason = _failure(flat, task.fail_final_error_m)
        record.update(failure=bool(reason), reason=reason)
    except Exception as exc:  # a failed run is a row, not a crashed campaign
        record["reason"] = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
    record["wall_s"] = time.perf_counter() - wall0
    return record


def run_batch(tasks: list[Task]) -> list[dict[str, Any]]:
    """Several rows in one Dask task (one round trip to the scheduler for all of them)."""
    return [run_task(t) for t in tasks]
