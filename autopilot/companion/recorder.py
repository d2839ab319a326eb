"""What a flight leaves for the report: telemetry samples and the loop's references, as VehicleTraces.

During the mission the recorder keeps every LOCAL_POSITION_NED and ATTITUDE a vehicle sends
(stamped with its ``time_boot_ms``) and, per loop tick, the references, setpoints and adaptive
states the loop used.  ``traces`` resamples both on one 100 Hz grid of mission time, as
``formation simulate`` logs: positions interpolated at their measurement times (so link latency
does not count as tracking error), the reference of the last tick carried to the grid time with
its own velocity and acceleration.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from autopilot.control.formation import REF_ACC, REF_N, REF_POS, REF_VEL
from autopilot.control.loop import KIND_QUAD, MET_THRUST_TV, MET_TILT_TV, SP_N, SP_PITCH, SP_ROLL, SP_THRUST
from autopilot.formation_loop import FormationLoop
from autopilot.metrics import VehicleTrace
from link import MAVLinkMessage, Vehicle

from .measurement import MeasuredState

GRID_HZ = 100.0

Disturbance = Callable[[np.ndarray], np.ndarray]
"""Mission time (n,) -> the true acceleration disturbance on north and east (n, 2), when known."""


@dataclass
class _Samples:
    boot_ms: list[int] = field(default_factory=list)
    arrived: list[float] = field(default_factory=list)
    values: list[tuple[float, ...]] = field(default_factory=list)

    def add(self, boot_ms: int, arrived: float, value: tuple[float, ...]) -> None:
        self.boot_ms.append(boot_ms)
        self.arrived.append(arrived)
        self.values.append(value)

    def times(self, offset_s: float | None) -> np.ndarray:
        """Measurement times on the companion clock (arrival times if the clock offset is unknown)."""
        if offset_s is None:
            return np.asarray(self.arrived)
        return np.asarray(self.boot_ms) * 1e-3 - offset_s


class FlightRecorder:
    """Telemetry and loop state of one mission flight; ``start`` at mission t = 0."""

    def __init__(self, loop: FormationLoop, now: Callable[[], float]) -> None:
        n, n_ticks = len(loop.vehicles), loop.n_ticks
        self._loop = loop
        self._now = now
        self.tick_t = np.full(n_ticks, np.nan)
        self.ref = np.zeros((n_ticks, n, REF_N))
        self.sp = np.zeros((n_ticks, n, SP_N))
        self.d_hat = np.zeros((n_ticks, n, 2))
        self.st_v = np.zeros((n_ticks, n, 2))
        self.ticks = 0
        self.t0: float | None = None  # companion time of mission t = 0
        self._positions = [_Samples() for _ in range(n)]
        self._yaws = [_Samples() for _ in range(n)]
        self._subscriptions: list[Callable[[], None]] = []  # what stops each listener
        self._quad_index = {i: int(loop.kidx[i]) for i in range(n) if loop.kind[i] == KIND_QUAD}

    def start(self, t0: float, vehicles: list[Vehicle], states: list[MeasuredState]) -> None:
        """Record from now on; ``t0`` is mission t = 0 on the companion clock."""
        self.t0 = t0
        for i, (vehicle, state) in enumerate(zip(vehicles, states, strict=True)):
            self._subscriptions.append(vehicle.listen(self._handler(i, vehicle, state)))  # what passed link's gates

    def stop(self) -> None:
        for stop_listening in self._subscriptions:
            stop_listening()
        self._subscriptions.clear()

    def _handler(self, i: int, vehicle: Vehicle, state: MeasuredState) -> Callable[[MAVLinkMessage], None]:
        positions, yaws = self._positions[i], self._yaws[i]

        def record(message: MAVLinkMessage) -> None:
            kind = message.get_type()
            if kind == "LOCAL_POSITION_NED":
                attitude = vehicle.attitude
                yaw = attitude.yaw if attitude is not None else 0.0
                positions.add(message.time_boot_ms, self._now(),
                              state.position((message.x, message.y, message.z), yaw))
            elif kind == "ATTITUDE":
                yaws.add(message.time_boot_ms, self._now(), (message.yaw,))

        return record

    def record_tick(self, mission_t: float) -> None:
        """The loop's state after the step of mission time ``mission_t``."""
        k = self.ticks
        if k >= self.tick_t.shape[0]:
            return
        loop = self._loop
        self.tick_t[k] = mission_t
        self.ref[k] = loop.cur_ref
        self.sp[k] = loop.sp
        controller, state = loop.position, loop.loops.quads.state
        if controller.has_estimate:
            for i, q in self._quad_index.items():
                self.d_hat[k, i] = state[q, list(controller.d_hat_index)]
                if controller.integral_index[0] >= 0:
                    self.st_v[k, i] = state[q, list(controller.integral_index)]
        self.ticks = k + 1

    def traces(self, offsets: list[float | None], disturbance: Disturbance | None) -> list[VehicleTrace]:
        """One trace per vehicle on the common grid; ``offsets``: each vehicle's clock offset (s)."""
        loop, n_ticks = self._loop, self.ticks
        assert self.t0 is not None, "the recorder was never started"
        tick_t = self.tick_t[:n_ticks]
        t = np.arange(int(np.floor(tick_t[-1] * GRID_HZ + 1e-9)) + 1) / GRID_HZ
        k = np.clip(np.searchsorted(tick_t, t, side="right") - 1, 0, n_ticks - 1)
        age = (t - tick_t[k])[:, None]
        true_dist = disturbance(t) if disturbance is not None else None
        traces = []
        for i, config in enumerate(loop.vehicles):
            ref = self.ref[k, i]
            ref_pos = (ref[:, REF_POS:REF_POS + 3] + ref[:, REF_VEL:REF_VEL + 3] * age
                       + 0.5 * ref[:, REF_ACC:REF_ACC + 3] * age**2)
            pos = self._resample(self._positions[i], offsets[i], t, 3)
            yaw = self._resample(self._yaws[i], offsets[i], t, 1, unwrap=True)[:, 0]
            sp = self.sp[k, i]
            extra = {"roll_cmd": sp[:, SP_ROLL], "pitch_cmd": sp[:, SP_PITCH], "thrust_cmd": sp[:, SP_THRUST]}
            is_quad = loop.kind[i] == KIND_QUAD
            if not is_quad:
                ref_pos[:, 2] = pos[:, 2]  # a rover has no altitude reference
            if is_quad and true_dist is not None:  # the estimates only plot against the true disturbance
                extra["disturbance"] = true_dist
                if loop.position.has_estimate:
                    extra["d_hat"] = self.d_hat[k, i]
                    extra["compensation"] = self.d_hat[k, i] + self.st_v[k, i]
            traces.append(VehicleTrace(
                name=config.name, kind=config.type, t=t, pos=pos, ref_pos=ref_pos, yaw=yaw,
                thrust_variation_n=float(loop.variation[i, MET_THRUST_TV]),
                tilt_variation_rad=float(loop.variation[i, MET_TILT_TV]),
                follows=config.follow, offset_m=config.offset_m, extra=extra,
            ))
        return traces

    def _resample(self, samples: _Samples, offset_s: float | None, t: np.ndarray, width: int,
                  unwrap: bool = False) -> np.ndarray:
        assert self.t0 is not None
        if not samples.values:
            return np.full((t.shape[0], width), np.nan)
        times = samples.times(offset_s) - self.t0
        values = np.asarray(samples.values, dtype=float)
        order = np.argsort(times, kind="stable")  # reordered datagrams
        times, values = times[order], values[order]
        if unwrap:
            values = np.unwrap(values, axis=0)
        return np.column_stack([np.interp(t, times, values[:, j]) for j in range(width)])
