"""What each emulated vehicle flies: plant + onboard loops at 1 kHz, one vehicle per call.

Quadrotor: an onboard control mode (``CTRL_*``) turns the setpoint vector (``SPQ_*``) into
attitude/thrust setpoints; ``sitl.plant.quad_onboard_step`` (the attitude SMC, gains
``GAIN_SETS['paper']`` by default, the '+' mixer and RK4 of (1)-(6) with ground contact, the same
step the in-process kernel runs) does the rest.

- ``CTRL_MOTORS_OFF``: disarmed, no thrust.  ``CTRL_IDLE``: armed on the ground, idle thrust.
- ``CTRL_ATTITUDE``: roll/pitch/yaw setpoint + normalised thrust (U1 = thrust * 4 * rotor max,
  so ``hover_thrust_normalized`` hovers), optional body-rate feed-forward.
- ``CTRL_BODY_RATE``: body rates + thrust: the attitude SMC with the attitude error removed (its
  setpoint is the measured attitude), i.e. its rate-tracking part.
- ``CTRL_POSITION``: NED position / velocity / acceleration targets (NaN = axis not set, as PX4's
  trajectory setpoint) through PX4's PositionControl (``sitl.px4_position``: position P, velocity
  limited by MPC_XY_VEL_MAX, velocity PID, tilt-limited thrust scaled by MPC_THR_HOVER, PX4's
  anti-windup) at 250 Hz with PX4's default gains.

Rover: (70)-(71) driven by its reference inputs (u_r, omega_r).

``advance_quad`` / ``advance_rover`` advance one vehicle by n physics steps in one call and
allocate nothing; ``QuadModel`` / ``RoverModel`` own the arrays and give them names.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from autopilot.control._jit import jit
from autopilot.control.params import QUAD_MASS, QUAD_ROTOR_MAX, GainSet, QuadParams, ThrustLimits, UgvParams
from autopilot.control.position import LIM_N, LIM_THRUST_MAX, LIM_THRUST_MIN, LIM_TILT_MAX
from autopilot.control.rotation import Vector3, body_rates
from autopilot.control.smc import STATE_N, wrap_angle
from autopilot.control.ugv import UGV_POINT_OFFSET

from .estimator import E_INIT, E_N, EP_ON, estimate_view
from .estimator_io import odometry_covariances
from .physics import ACT_N, ACT_U1, Q_EUL, Q_N, Q_POS, Q_RATE, Q_VEL, R_HEADING, R_N, R_SPEED, R_X, R_Y, R_YAW_RATE
from .plant import quad_onboard_step, resting, rover_onboard_step
from .px4_position import S_PREV_VEL, pack_gains, px4_position_control
from .rigid_body import X_INIT, X_N
from .sensed import sensed_onboard_step
from .sensors import SP_GYRO_SIGMA, SS_N

PHYSICS_HZ = 1000
PHYSICS_DT = 1.0 / PHYSICS_HZ
POSITION_LOOP_EVERY = 4  # physics steps per run of the onboard position loop (250 Hz)
IDLE_THRUST = 0.05  # normalised thrust of armed motors on the ground
FREEZE_ON_GROUND = True  # the attitude SMC does not integrate while resting on the ground (sitl.plant)

CTRL_MOTORS_OFF = 0
CTRL_IDLE = 1
CTRL_ATTITUDE = 2
CTRL_BODY_RATE = 3
CTRL_POSITION = 4

# Setpoint vector of a quadrotor.
SPQ_EULER = 0  # 3: roll, pitch, yaw [rad]; in CTRL_POSITION roll/pitch are the position loop's output
SPQ_RATE = 3  # 3: body rates p, q, r [rad/s]: the setpoint in CTRL_BODY_RATE, feed-forward in CTRL_ATTITUDE
SPQ_THRUST = 6  # normalised collective thrust; the position loop's output in CTRL_POSITION
SPQ_POS = 7  # 3: NED position target [m], NaN = free
SPQ_VEL = 10  # 3: NED velocity target [m/s], NaN = not set
SPQ_ACC = 13  # 3: NED acceleration feed-forward [m/s^2], NaN = not set
SPQ_YAW_RATE = 16  # [rad/s], integrated into the yaw setpoint in CTRL_POSITION
SPQ_HOVER_THRUST = 17  # MPC_THR_HOVER
SPQ_XY_SPEED_MAX = 18  # MPC_XY_VEL_MAX [m/s]: horizontal velocity-setpoint limit
SPQ_N = 19


@jit
def _euler_rates(euler, p, q, r, out):
    """ZYX Euler-angle rates of the body rates (p, q, r) at attitude ``euler``."""
    s_r = math.sin(euler[0])
    c_r = math.cos(euler[0])
    c_p = max(math.cos(euler[1]), 1e-3)
    t_p = math.sin(euler[1]) / c_p
    a = q * s_r + r * c_r
    out[0] = p + a * t_p
    out[1] = q * c_r - r * s_r
    out[2] = a / c_p


@jit
def _position_loop(x, sp, pid_state, pid_gains, limits, dt, adapt, scratch):
    """Writes the roll/pitch/thrust setpoints that track the position-mode targets of ``sp``
    (PX4's PositionControl, ``sitl.px4_position``)."""
    att = scratch[4]
    px4_position_control(x[Q_POS:Q_POS + 3], x[Q_VEL:Q_VEL + 3], sp[SPQ_POS:SPQ_POS + 3], sp[SPQ_VEL:SPQ_VEL + 3],
                         sp[SPQ_ACC:SPQ_ACC + 3], sp[SPQ_EULER + 2], pid_state, pid_gains, sp[SPQ_XY_SPEED_MAX],
                         limits[LIM_TILT_MAX], sp[SPQ_HOVER_THRUST], limits[LIM_THRUST_MIN], limits[LIM_THRUST_MAX],
                         dt, adapt, scratch[0:4], att)
    sp[SPQ_EULER + 0] = att[0]
    sp[SPQ_EULER + 1] = att[1]
    sp[SPQ_THRUST] = att[2]


@jit
def advance_quad(step0, n_steps, dt, control, x, act, plant, nominal, dist, ground_down, sp,
                 att_gains, att_state, pid_gains, pid_state, limits, work, scratch, sens_params, sens, est_params,
                 est):
    """Advance one quadrotor from physics step ``step0`` by ``n_steps``; returns ground contact.

    The onboard control mode turns ``sp`` into an attitude/thrust setpoint, ``quad_onboard_step``
    (``sitl.plant``, shared with the in-process kernel) does the rest.  The loops' integrators
    freeze while the vehicle rests on the ground.  ``scratch`` is (9, 3).  With an estimator
    (``est_params[EP_ON]``, realistic profile) the vehicle flies on it: its loops read the estimate
    (``sitl.sensed``); else (empty rows) on the truth.
    """
    sensed = est_params.shape[0] > 0 and est_params[EP_ON] > 0.0
    acc_ff = scratch[5]
    ff = scratch[6]
    moment = scratch[7]
    grounded = resting(x, ground_down)
    attitude_on = control != CTRL_MOTORS_OFF and control != CTRL_IDLE
    for step in range(step0, step0 + n_steps):
        if sensed and est[E_INIT] > 0.0 and x[X_INIT] != 0.0:
            estimate_view(est, x)  # the onboard loops below read the estimate; the step restores the truth
        eul = sp[SPQ_EULER:SPQ_EULER + 3]
        if not attitude_on:
            thrust = 0.0 if control == CTRL_MOTORS_OFF else IDLE_THRUST
        else:
            if control == CTRL_POSITION:
                if step % POSITION_LOOP_EVERY == 0:
                    _position_loop(x, sp, pid_state, pid_gains, limits, POSITION_LOOP_EVERY * dt,
                                   not resting(x, ground_down), scratch)
                eul[2] = wrap_angle(eul[2] + sp[SPQ_YAW_RATE] * dt)
                ff[0] = 0.0
                ff[1] = 0.0
                ff[2] = sp[SPQ_YAW_RATE]
            else:
                _euler_rates(x[Q_EUL:Q_EUL + 3], sp[SPQ_RATE], sp[SPQ_RATE + 1], sp[SPQ_RATE + 2], ff)
                if control == CTRL_BODY_RATE:
                    eul = x[Q_EUL:Q_EUL + 3]
            thrust = sp[SPQ_THRUST]
        if sensed:
            grounded = sensed_onboard_step(step, x, act, plant, nominal, dist, ground_down, eul, ff, thrust,
                                           attitude_on, att_gains, att_state, dt, FREEZE_ON_GROUND, acc_ff, moment,
                                           work, sens_params, sens, est_params, est)
        else:
            grounded = quad_onboard_step(x, act, plant, nominal, dist, ground_down, eul, ff, thrust, attitude_on,
                                         att_gains, att_state, dt, FREEZE_ON_GROUND, acc_ff, moment, work)
    return grounded


@jit
def advance_rover(n_steps, dt, x, u_r, w_r, params, dist, work):
    """Advance one rover by ``n_steps`` with its reference inputs held."""
    for _ in range(n_steps):
        rover_onboard_step(x, u_r, w_r, params, dist, dt, work)


@dataclass(frozen=True)
class Kinematics:
    """One vehicle's state as its telemetry reports it (NED world, FRD body): the truth, or its estimate."""

    position: Vector3  # m
    velocity: Vector3  # m/s
    euler: Vector3  # rad: roll, pitch, yaw
    body_rates: Vector3  # rad/s: p, q, r
    pose_covariance: tuple[float, ...] | None = None  # ODOMETRY's 21 (sitl.estimator.odometry_covariances)
    velocity_covariance: tuple[float, ...] | None = None


class QuadModel:
    """One quadrotor: state, plant, onboard loop gains and states, and the current setpoint."""

    kind = "quad"

    def __init__(self, airframe: QuadParams, gains: GainSet, limits: ThrustLimits, start_ned: Vector3, yaw: float,
                 ground_down: float, a_scale: float, b_scale: float,
                 realistic: Callable[[np.ndarray], np.ndarray] | None = None,
                 sensing: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.airframe = airframe
        self._scales = (a_scale, b_scale)
        self._realistic = realistic  # paper row -> realistic row (sitl.rigid_body.row_builder); None: paper
        self.nominal = airframe.model_vector()
        self.plant = self.nominal.copy() if realistic is None else realistic(self.nominal)
        self.x = np.zeros(Q_N if realistic is None else X_N)
        self.x[Q_POS:Q_POS + 3] = start_ned
        self.x[Q_POS + 2] = ground_down
        self.x[Q_EUL + 2] = yaw
        self.act = np.zeros(ACT_N)
        self.dist = np.zeros(3)
        self.ground_down = float(ground_down)
        self.sp = np.zeros(SPQ_N)
        self.sp[SPQ_HOVER_THRUST] = airframe.hover_thrust_normalized
        self.sp[SPQ_XY_SPEED_MAX] = 12.0  # PX4's MPC_XY_VEL_MAX until the firmware sets its parameter
        self.att_gains = gains.attitude.pack()
        self.att_state = np.zeros((3, STATE_N))
        self.pid_gains = pack_gains()  # PX4's position-loop defaults (the mission's gains.pid is the companion's)
        self.pid_state = np.zeros((3, 3))
        self.limits = np.zeros(LIM_N)
        self.limits[LIM_TILT_MAX] = limits.tilt_max
        self.limits[LIM_THRUST_MIN] = limits.thrust_min_normalized
        self.limits[LIM_THRUST_MAX] = limits.thrust_max_normalized
        self.control = CTRL_MOTORS_OFF
        self.grounded = True
        self.steps = 0  # physics steps run so far (phases the position loop)
        self._work = np.zeros((5, Q_N))
        self._scratch = np.zeros((9, 3))
        # sensors and estimator rows (sitl.sensors.sensor_params, sitl.estimator.estimator_params); None: truth
        none = (np.zeros(0), np.zeros(0))
        self.sens_params: np.ndarray = (sensing or none)[0]
        self.est_params: np.ndarray = (sensing or none)[1]
        self.sens = np.zeros(SS_N if sensing is not None else 0)
        self.est = np.zeros(E_N if sensing is not None else 0)

    # --- plant configuration ---------------------------------------------------------------------

    def configure_plant(self, mass: float, uncertainty: bool) -> None:
        """True mass [kg] and the paper's parametric uncertainty (plant only; the loops keep the nominal model)."""
        scales = self._scales if uncertainty else (1.0, 1.0)
        self.plant = self.airframe.model_vector(*scales)
        self.plant[QUAD_MASS] = mass
        if self._realistic is not None:
            self.plant = self._realistic(self.plant)

    def set_tilt_max(self, radians: float) -> None:
        self.limits[LIM_TILT_MAX] = radians

    def set_hover_thrust(self, normalized: float) -> None:
        self.sp[SPQ_HOVER_THRUST] = normalized

    def set_xy_speed_max(self, speed: float) -> None:
        self.sp[SPQ_XY_SPEED_MAX] = speed

    # --- onboard control modes -------------------------------------------------------------------

    def motors_off(self) -> None:
        self.control = CTRL_MOTORS_OFF

    def idle(self) -> None:
        self.control = CTRL_IDLE

    def attitude(self, euler: Vector3, thrust: float, rate_ff: Vector3 = (0.0, 0.0, 0.0)) -> None:
        self.sp[SPQ_EULER:SPQ_EULER + 3] = euler
        self.sp[SPQ_RATE:SPQ_RATE + 3] = rate_ff
        self.sp[SPQ_THRUST] = thrust
        self.control = CTRL_ATTITUDE

    def body_rate(self, rates: Vector3, thrust: float) -> None:
        self.sp[SPQ_RATE:SPQ_RATE + 3] = rates
        self.sp[SPQ_THRUST] = thrust
        self.control = CTRL_BODY_RATE

    def position(self, pos: Vector3, vel: Vector3, acc: Vector3, yaw: float, yaw_rate: float = 0.0) -> None:
        """Targets of the onboard position loop; NaN components are not set (see ``_position_loop``)."""
        if self.control != CTRL_POSITION:
            self.pid_state[:] = 0.0
            self.pid_state[:, S_PREV_VEL] = self.x[Q_VEL:Q_VEL + 3]
            self.sp[SPQ_THRUST] = self.sp[SPQ_HOVER_THRUST]
            self.sp[SPQ_EULER:SPQ_EULER + 2] = self.x[Q_EUL:Q_EUL + 2]
        self.sp[SPQ_POS:SPQ_POS + 3] = pos
        self.sp[SPQ_VEL:SPQ_VEL + 3] = vel
        self.sp[SPQ_ACC:SPQ_ACC + 3] = acc
        self.sp[SPQ_EULER + 2] = yaw
        self.sp[SPQ_YAW_RATE] = yaw_rate
        self.control = CTRL_POSITION

    # --- stepping and state ----------------------------------------------------------------------

    def advance(self, n_steps: int) -> None:
        self.grounded = bool(advance_quad(
            self.steps, n_steps, PHYSICS_DT, self.control, self.x, self.act, self.plant, self.nominal,
            self.dist, self.ground_down, self.sp, self.att_gains, self.att_state, self.pid_gains, self.pid_state,
            self.limits, self._work, self._scratch, self.sens_params, self.sens, self.est_params, self.est,
        ))
        self.steps += n_steps

    @property
    def load_fraction(self) -> float:
        """Realised collective thrust as a fraction of the maximum (drives the battery model)."""
        return float(self.act[ACT_U1]) / (4.0 * float(self.plant[QUAD_ROTOR_MAX]))

    @property
    def yaw(self) -> float:
        return float(self.x[Q_EUL + 2])

    @property
    def position_ned(self) -> Vector3:
        return (float(self.x[Q_POS]), float(self.x[Q_POS + 1]), float(self.x[Q_POS + 2]))

    @property
    def velocity_ned(self) -> Vector3:
        return (float(self.x[Q_VEL]), float(self.x[Q_VEL + 1]), float(self.x[Q_VEL + 2]))

    def kinematics(self) -> Kinematics:
        """The truth, or with an estimator (once running) the estimate and its covariances."""
        if self.est.size and self.est[E_INIT] > 0.0:
            view = np.zeros(Q_N)
            estimate_view(self.est, view)
            pose, vel = odometry_covariances(self.est, float(self.sens_params[SP_GYRO_SIGMA]) ** 2)
            k = _kinematics(view.tolist())
            return Kinematics(k.position, k.velocity, k.euler, k.body_rates, tuple(pose), tuple(vel))
        return _kinematics(self.x.tolist())


def _kinematics(x: list[float]) -> Kinematics:
    """The ``Kinematics`` of a paper state view (position, velocity, Euler angles and rates)."""
    euler = (x[Q_EUL], x[Q_EUL + 1], x[Q_EUL + 2])
    return Kinematics(
        position=(x[Q_POS], x[Q_POS + 1], x[Q_POS + 2]),
        velocity=(x[Q_VEL], x[Q_VEL + 1], x[Q_VEL + 2]),
        euler=euler,
        body_rates=body_rates(euler, (x[Q_RATE], x[Q_RATE + 1], x[Q_RATE + 2])),
    )


class RoverModel:
    """One unicycle rover (70)-(71): state and the reference inputs it is driven with."""

    kind = "rover"

    def __init__(self, params: UgvParams, start_ned: Vector3, yaw: float, ground_down: float) -> None:
        self.params = params.pack()
        self.x = np.zeros(R_N)
        self.x[R_X], self.x[R_Y], self.x[R_HEADING] = start_ned[0], start_ned[1], yaw
        self.ground_down = float(ground_down)
        self.speed_ref = 0.0  # u_r [m/s]
        self.yaw_rate_ref = 0.0  # omega_r [rad/s]
        self.dist = np.zeros(3)
        self._work = np.zeros((5, R_N))

    @property
    def point_offset(self) -> float:
        return float(self.params[UGV_POINT_OFFSET])

    def drive(self, speed: float, yaw_rate: float) -> None:
        self.speed_ref = speed
        self.yaw_rate_ref = yaw_rate

    def stop(self) -> None:
        self.drive(0.0, 0.0)

    def advance(self, n_steps: int) -> None:
        advance_rover(n_steps, PHYSICS_DT, self.x, self.speed_ref, self.yaw_rate_ref, self.params, self.dist,
                      self._work)

    @property
    def load_fraction(self) -> float:
        """Drive effort: the reference speed as a fraction of 1 m/s (drives the battery model)."""
        return min(abs(self.speed_ref), 1.0)

    @property
    def yaw(self) -> float:
        return float(self.x[R_HEADING])

    @property
    def position_ned(self) -> Vector3:
        return (float(self.x[R_X]), float(self.x[R_Y]), self.ground_down)

    @property
    def velocity_ned(self) -> Vector3:
        return self.kinematics().velocity

    def kinematics(self) -> Kinematics:
        h, u, w = float(self.x[R_HEADING]), float(self.x[R_SPEED]), float(self.x[R_YAW_RATE])
        a = self.point_offset
        c, s = math.cos(h), math.sin(h)
        return Kinematics(
            position=self.position_ned,
            velocity=(u * c - a * w * s, u * s + a * w * c, 0.0),  # (70)
            euler=(0.0, 0.0, h),
            body_rates=(0.0, 0.0, w),
        )
