"""The companion's loops for a whole mission: arrays built once, then one ``step`` per loop tick.

``FormationLoop.from_mission`` packs everything ``autopilot.control.loop.companion_step`` needs
(vehicle order and roles, reference tables sampled at the loop rate, gains of the chosen
controller, controller and governor states, setpoints); ``start`` initialises the formation
governors from the vehicles' measured state, ``step(k, meas)`` runs loop tick k.  The in-process
simulator (sitl.inprocess) and the MAVLink companion (autopilot.companion) both fly through this
class, so they run the same control code on the same arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .control import loop as C
from .control.formation import FORM_N, REF_N, formation_init
from .control.position import LIM_N, LIM_THRUST_MAX, LIM_THRUST_MIN, LIM_TILT_MAX
from .control.smc import STATE_N
from .control.ugv import UGV_N, UGV_STATE_N
from .mission import Mission, VehicleConfig


@dataclass
class FormationLoop:
    vehicles: list[VehicleConfig]
    controller: str
    gains: str
    dt: float  # loop period, s
    kind: np.ndarray
    kidx: np.ndarray
    leader: np.ndarray
    ctrl_kind: np.ndarray
    traj_index: np.ndarray
    traj_tables: np.ndarray  # (n_own, n_ticks, REF_N)
    quad_nominal: np.ndarray
    att_gains: np.ndarray  # onboard attitude gains of the selected set (the vehicles' own loop)
    pos_gains: np.ndarray
    pos_state: np.ndarray
    pid_gains: np.ndarray
    pid_state: np.ndarray
    limits: np.ndarray
    rover_params: np.ndarray
    rover_gains: np.ndarray
    rover_state: np.ndarray
    form_offset: np.ndarray
    form_gains: np.ndarray
    form_state: np.ndarray
    cur_ref: np.ndarray
    cmd_acc: np.ndarray
    sp: np.ndarray  # (n, SP_N) latest setpoints
    variation: np.ndarray  # (n, MET_N) accumulated command variation
    scratch: np.ndarray

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.vehicles]

    @property
    def n_ticks(self) -> int:
        return self.traj_tables.shape[1]

    @classmethod
    def from_mission(cls, mission: Mission, *, controller: str | None = None, gains: str | None = None,
                     rate_hz: float | None = None, duration_s: float | None = None) -> "FormationLoop":
        controller = mission.resolve_controller(controller)
        gains = mission.resolve_gains("simulate", gains)  # fly passes its own (Mission.resolve_gains("fly", ...))
        dt = 1.0 / mission.resolve_rate_hz("simulate", rate_hz)
        gain_set = mission.gain_set(gains)
        vehicles = mission.ordered_vehicles()
        index = {v.name: i for i, v in enumerate(vehicles)}
        kinds = [v.type for v in vehicles]
        quads = [i for i, k in enumerate(kinds) if k == "quad"]
        rovers = [i for i, k in enumerate(kinds) if k == "rover"]
        nq, nr, n = len(quads), len(rovers), len(vehicles)

        n_ticks = int(round((duration_s or mission.duration_s) / dt)) + 2
        times = np.arange(n_ticks) * dt
        trajectories = {v.name: mission.trajectory_for(v) for v in vehicles}
        own = [name for name, tr in trajectories.items() if tr is not None]
        traj_tables = np.stack([trajectories[name].evaluate(times).table() for name in own])

        position = gain_set.position.linear() if controller == "ast" else gain_set.position
        lim = np.zeros(LIM_N)
        lim[LIM_TILT_MAX] = mission.limits.tilt_max
        lim[LIM_THRUST_MIN] = mission.limits.thrust_min_normalized
        lim[LIM_THRUST_MAX] = mission.limits.thrust_max_normalized
        airframe = mission.airframe
        sp = np.zeros((n, C.SP_N))
        for i in quads:
            sp[i, C.SP_THRUST] = airframe.hover_thrust_normalized
            sp[i, C.SP_U1] = airframe.mass * airframe.gravity
        form_offset = np.zeros((n, 3))
        for i, v in enumerate(vehicles):
            if v.offset_m is not None:
                form_offset[i] = v.offset_m
        return cls(
            vehicles=vehicles, controller=controller, gains=gains, dt=dt,
            kind=np.array([C.KIND_QUAD if k == "quad" else C.KIND_ROVER for k in kinds], dtype=np.int64),
            kidx=np.array([quads.index(i) if k == "quad" else rovers.index(i) for i, k in enumerate(kinds)], dtype=np.int64),
            leader=np.array([index[v.follow] if v.follow else -1 for v in vehicles], dtype=np.int64),
            ctrl_kind=np.full(n, C.CTRL_PID if controller == "pid" else C.CTRL_SMC, dtype=np.int64),
            traj_index=np.array([own.index(v.name) if v.name in own else -1 for v in vehicles], dtype=np.int64),
            traj_tables=traj_tables,
            quad_nominal=np.tile(airframe.model_vector(), (nq, 1)),
            att_gains=np.tile(gain_set.attitude.pack(), (nq, 1, 1)),
            pos_gains=np.tile(position.pack(), (nq, 1, 1)),
            pos_state=np.zeros((nq, 3, STATE_N)),
            pid_gains=np.tile(gain_set.pid.pack(), (nq, 1)),
            pid_state=np.zeros((nq, 3, 2)),
            limits=np.tile(lim, (nq, 1)),
            rover_params=np.tile(mission.ugv.pack(), (nr, 1)) if nr else np.zeros((0, UGV_N)),
            rover_gains=np.tile(gain_set.ugv.pack(), (max(nr, 1), 1)),
            rover_state=np.zeros((max(nr, 1), UGV_STATE_N)),
            form_offset=form_offset,
            form_gains=np.tile(gain_set.formation.pack(), (n, 1, 1)),
            form_state=np.zeros((n, FORM_N)),
            cur_ref=np.zeros((n, REF_N)),
            cmd_acc=np.zeros((n, 3)),
            sp=sp,
            variation=np.zeros((n, C.MET_N)),
            scratch=np.zeros((2, 3)),
        )

    def reference_at_start(self, i: int) -> np.ndarray:
        """Reference row (REF_* layout) at t = 0 of the vehicle that vehicle ``i`` ultimately follows."""
        root = i
        while self.leader[root] >= 0:
            root = int(self.leader[root])
        return self.traj_tables[self.traj_index[root], 0]

    def start(self, meas: np.ndarray) -> None:
        """Initialise every follower's governor at its measured offset (no reference jump)."""
        for i in range(len(self.vehicles)):
            lead = int(self.leader[i])
            if lead >= 0:
                m, lm = meas[i], meas[lead]
                formation_init(lm[C.M_POS:C.M_POS + 3], lm[C.M_EUL + 2], m[C.M_POS:C.M_POS + 3], m[C.M_EUL + 2],
                               self.form_state[i])
            self.sp[i, C.SP_YAW] = meas[i, C.M_EUL + 2]

    def step(self, tick: int, meas: np.ndarray) -> np.ndarray:
        """Run loop tick ``tick`` on the measured states ``meas`` (n, M_N); returns the setpoints."""
        C.companion_step(tick, self.dt, self.kind, self.kidx, self.leader, self.ctrl_kind, self.traj_index,
                         self.traj_tables, meas, self.quad_nominal, self.pos_gains, self.pos_state, self.pid_gains,
                         self.pid_state, self.limits, self.rover_params, self.rover_gains, self.rover_state,
                         self.form_offset, self.form_gains, self.form_state, self.cur_ref, self.cmd_acc, self.sp,
                         self.variation, self.scratch)
        return self.sp
