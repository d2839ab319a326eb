"""Typed physical parameters and controller gains, with the paper's values as defaults.

Table 1 (airframe), Tables 2-3 (attitude, altitude and position gains; leader and followers use
the same values), Section IV (formation gains), ref. [52] (UGV model).  Every dataclass is frozen;
``dataclasses.replace`` makes variants, and the mission loader overrides fields by name.

Two gain sets ship (``GAIN_SETS``): ``paper`` -- Tables 2-3 under the reading documented in
docs/control.md -- and ``tuned`` -- our own set for discrete time at a 100 Hz companion rate with
link delay.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from . import smc

GRAVITY = 9.81  # m/s^2


@dataclass(frozen=True)
class QuadParams:
    """Airframe of one quadrotor (Table 1) plus the actuator limits the paper leaves out."""

    mass: float = field(default=0.65, metadata={"gt": 0.0, "le": 1000.0})  # kg, m_Q
    arm_length: float = field(default=0.23, metadata={"gt": 0.0, "le": 10.0})  # m, l
    rotor_inertia: float = field(default=6.5e-5, metadata={"ge": 0.0, "le": 10.0})  # kg m^2, J_r
    inertia_x: float = field(default=7.5e-3, metadata={"gt": 0.0, "le": 1000.0})  # kg m^2, I_x
    inertia_y: float = field(default=7.5e-3, metadata={"gt": 0.0, "le": 1000.0})  # kg m^2, I_y
    inertia_z: float = field(default=1.3e-2, metadata={"gt": 0.0, "le": 1000.0})  # kg m^2, I_z
    gravity: float = field(default=GRAVITY, metadata={"gt": 0.0, "le": 100.0})  # NED: down is +g
    # total maximum rotor thrust / weight
    thrust_to_weight: float = field(default=2.0, metadata={"ge": 1.2, "le": 100.0})
    # m, rotor drag torque / rotor thrust
    yaw_moment_per_thrust: float = field(default=0.016, metadata={"gt": 0.0, "le": 10.0})
    # N/(rad/s)^2, gives rotor speeds for Omega_r
    rotor_thrust_coefficient: float = field(default=3.0e-6, metadata={"gt": 0.0, "le": 1.0})

    @property
    def max_total_thrust(self) -> float:
        return self.thrust_to_weight * self.mass * self.gravity

    @property
    def hover_thrust_normalized(self) -> float:
        """Normalised thrust that holds hover (PX4's MPC_THR_HOVER)."""
        return 1.0 / self.thrust_to_weight

    # Coefficients of (21), (24), (26).
    @property
    def a1(self) -> float:
        return (self.inertia_y - self.inertia_z) / self.inertia_x

    @property
    def a2(self) -> float:
        return self.rotor_inertia / self.inertia_x

    @property
    def a3(self) -> float:
        return (self.inertia_z - self.inertia_x) / self.inertia_y

    @property
    def a4(self) -> float:
        return self.rotor_inertia / self.inertia_y

    @property
    def a5(self) -> float:
        return (self.inertia_x - self.inertia_y) / self.inertia_z

    @property
    def b1(self) -> float:
        return 1.0 / self.inertia_x

    @property
    def b2(self) -> float:
        return 1.0 / self.inertia_y

    @property
    def b3(self) -> float:
        return 1.0 / self.inertia_z

    def model_vector(self, a_scale: float = 1.0, b_scale: float = 1.0) -> np.ndarray:
        """Packed model for the jitted plant/controller (``QUAD_*`` indices below).

        ``a_scale``/``b_scale`` multiply a1..a5 and b1..b3: the paper's parametric uncertainty
        (x2.5 and x1.75) applies to the plant only.
        """
        out = np.zeros(QUAD_N)
        out[QUAD_MASS] = self.mass
        out[QUAD_GRAVITY] = self.gravity
        out[QUAD_A1] = self.a1 * a_scale
        out[QUAD_A2] = self.a2 * a_scale
        out[QUAD_A3] = self.a3 * a_scale
        out[QUAD_A4] = self.a4 * a_scale
        out[QUAD_A5] = self.a5 * a_scale
        out[QUAD_B1] = self.b1 * b_scale
        out[QUAD_B2] = self.b2 * b_scale
        out[QUAD_B3] = self.b3 * b_scale
        out[QUAD_ARM] = self.arm_length
        out[QUAD_YAW_MOMENT] = self.yaw_moment_per_thrust
        out[QUAD_ROTOR_MAX] = self.max_total_thrust / 4.0
        out[QUAD_KF] = self.rotor_thrust_coefficient
        return out


QUAD_MASS = 0
QUAD_GRAVITY = 1
QUAD_A1 = 2
QUAD_A2 = 3
QUAD_A3 = 4
QUAD_A4 = 5
QUAD_A5 = 6
QUAD_B1 = 7
QUAD_B2 = 8
QUAD_B3 = 9
QUAD_ARM = 10
QUAD_YAW_MOMENT = 11
QUAD_ROTOR_MAX = 12
QUAD_KF = 13
QUAD_N = 14


_ADAPTATION_CODES = {"69": smc.ADAPT_SLIDING, "45": smc.ADAPT_LYAPUNOV, "off": smc.ADAPT_OFF}


@dataclass(frozen=True)
class AxisGains:
    """Gains of one sliding-surface + super-twisting axis (see ``smc.sts_axis``)."""

    k_e: float
    k_ed: float
    k_term: float
    gamma: float
    kd_sqrt: float
    kd_int: float
    zeta: float = 0.0
    guard: float = 1e-3
    d_min: float = -50.0
    d_max: float = 50.0
    # adaptive law: "69" D' = -zeta S, "45" D' = -zeta q^T eta, "off" D = 0
    adaptation: Literal["69", "45", "off"] = "69"
    v_limit: float = 50.0
    implicit: bool = False  # implicit discretisation of the sig(S)^0.5 term (smc.implicit_sqrt_term)
    kd_lin: float = 0.0  # linear reaching term (Moreno's generalised super twisting); not in the paper
    terminal: bool = True  # ablation: false drops the terminal term (a linear surface with the same k_e)
    twisting: bool = True  # ablation: false drops the super-twisting terms sig(S)^0.5 and v
    e_max: float = 0.0  # error clamp: |e| beyond it enters the surface as +-e_max (0: none); m or rad
    anti_windup: bool = True  # no integration of v, D_hat deeper into a tilt/thrust limit (position axes)

    def __post_init__(self) -> None:
        if not self.k_ed > 0.0:
            raise ValueError(f"k_ed must be > 0, got {self.k_ed}")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {self.gamma}")
        if not self.guard > 0.0:
            raise ValueError(f"guard must be > 0, got {self.guard}")
        if not self.d_min <= self.d_max:
            raise ValueError(f"d_min must be <= d_max, got {self.d_min} > {self.d_max}")
        if self.adaptation not in _ADAPTATION_CODES:
            raise ValueError(f"adaptation must be '69', '45' or 'off', got {self.adaptation!r}")
        for name in ("k_e", "k_term", "kd_sqrt", "kd_int", "zeta", "v_limit", "kd_lin", "e_max"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    def guard_for_slope(self, ratio: float) -> AxisGains:
        """This axis with the guard band at which the terminal term's slope at e = 0 is
        ``ratio * k_e``: the band ``|e| < guard`` where the C1 blend replaces sig(e)^gamma.

        The blend's slope at 0 is ``k_term (3-gamma)/2 guard^(gamma-1)``; solving for the guard
        bounds how much the terminal term can stiffen the surface near e = 0, which is what a
        discrete-time loop can stand (docs/control.md, "guard band").
        """
        if self.k_term == 0.0:
            return self
        slope = self.k_term * 0.5 * (3.0 - self.gamma)
        guard = (slope / (ratio * self.k_e)) ** (1.0 / (1.0 - self.gamma))
        return dataclasses.replace(self, guard=guard)

    def linear(self) -> AxisGains:
        """The same axis without the terminal term (AST-SMC's linear surface)."""
        return dataclasses.replace(self, k_term=0.0)

    def pack(self, out: np.ndarray | None = None) -> np.ndarray:
        g = np.zeros(smc.AXIS_N) if out is None else out
        g[smc.AXIS_K_E] = self.k_e
        g[smc.AXIS_K_ED] = self.k_ed
        g[smc.AXIS_K_TERM] = self.k_term
        g[smc.AXIS_GAMMA] = self.gamma
        g[smc.AXIS_GUARD] = self.guard
        g[smc.AXIS_KD_SQRT] = self.kd_sqrt
        g[smc.AXIS_KD_INT] = self.kd_int
        g[smc.AXIS_ZETA] = self.zeta
        g[smc.AXIS_D_MIN] = self.d_min
        g[smc.AXIS_D_MAX] = self.d_max
        g[smc.AXIS_ADAPT_LAW] = _ADAPTATION_CODES[self.adaptation]
        g[smc.AXIS_V_LIMIT] = self.v_limit
        g[smc.AXIS_IMPLICIT] = 1.0 if self.implicit else 0.0
        g[smc.AXIS_KD_LIN] = self.kd_lin
        g[smc.AXIS_TERMINAL] = 1.0 if self.terminal else 0.0
        g[smc.AXIS_TWISTING] = 1.0 if self.twisting else 0.0
        g[smc.AXIS_E_MAX] = self.e_max
        g[smc.AXIS_ANTI_WINDUP] = 1.0 if self.anti_windup else 0.0
        return g


def _pack_axes(axes: tuple[AxisGains, ...]) -> np.ndarray:
    out = np.zeros((len(axes), smc.AXIS_N))
    for i, axis in enumerate(axes):
        axis.pack(out[i])
    return out


@dataclass(frozen=True)
class AttitudeGains:
    """Onboard attitude SMC (19)-(27); Table 2 rows k1..k6, kd1..kd6, k21/k34/k56, gamma."""

    roll: AxisGains = AxisGains(k_e=200.0, k_ed=1.0, k_term=500.0, gamma=0.25, kd_sqrt=70.0, kd_int=15.0)
    pitch: AxisGains = AxisGains(k_e=200.0, k_ed=1.0, k_term=250.0, gamma=0.25, kd_sqrt=50.0, kd_int=10.0)
    yaw: AxisGains = AxisGains(k_e=95.0, k_ed=1.0, k_term=50.0, gamma=0.25, kd_sqrt=4.6, kd_int=0.5)

    def pack(self) -> np.ndarray:
        return _pack_axes((self.roll, self.pitch, self.yaw))


@dataclass(frozen=True)
class PositionGains:
    """Position (40)-(45) and altitude (31)-(35) SMC, axes in NED order x (north), y (east), z (down)."""

    x: AxisGains
    y: AxisGains
    z: AxisGains

    def pack(self) -> np.ndarray:
        return _pack_axes((self.x, self.y, self.z))

    def linear(self) -> PositionGains:
        """AST-SMC: the same gains on linear sliding surfaces."""
        return PositionGains(self.x.linear(), self.y.linear(), self.z.linear())


@dataclass(frozen=True)
class PidGains:
    """PX4-style cascade: position P -> velocity PID -> acceleration (mc_pos_control's structure).

    Names follow PX4's MPC_* parameters; values are ours: the stiffest xy gains of a scan that
    stays stable at 100 Hz with 20 ms of link delay, the robustness the tuned SMC is held to
    (docs/control.md, "PID baseline").
    """

    xy_p: float = field(default=3.0, metadata={"ge": 0.0})  # MPC_XY_P, 1/s
    z_p: float = field(default=1.5, metadata={"ge": 0.0})  # MPC_Z_P
    xy_vel_p: float = field(default=12.0, metadata={"ge": 0.0})  # MPC_XY_VEL_P_ACC, 1/s
    xy_vel_i: float = field(default=16.0, metadata={"ge": 0.0})  # MPC_XY_VEL_I_ACC, 1/s^2
    xy_vel_d: float = field(default=0.2, metadata={"ge": 0.0})  # MPC_XY_VEL_D_ACC
    z_vel_p: float = field(default=6.0, metadata={"ge": 0.0})  # MPC_Z_VEL_P_ACC
    z_vel_i: float = field(default=3.0, metadata={"ge": 0.0})  # MPC_Z_VEL_I_ACC
    z_vel_d: float = field(default=0.0, metadata={"ge": 0.0})  # MPC_Z_VEL_D_ACC
    # MPC_XY_VEL_MAX, m/s (correction on top of the feed-forward)
    xy_vel_max: float = field(default=12.0, metadata={"gt": 0.0})
    z_vel_max: float = field(default=3.0, metadata={"gt": 0.0})  # MPC_Z_VEL_MAX_UP/DN
    integrator_limit: float = field(default=8.0, metadata={"ge": 0.0})  # m/s^2 on the integral terms
    anti_windup: bool = True  # PX4's anti-windup of the velocity integrals at the tilt/thrust limits

    def pack(self) -> np.ndarray:
        return np.array(
            [
                self.xy_p, self.z_p, self.xy_vel_p, self.xy_vel_i, self.xy_vel_d, self.z_vel_p,
                self.z_vel_i, self.z_vel_d, self.xy_vel_max, self.z_vel_max, self.integrator_limit,
                1.0 if self.anti_windup else 0.0,
            ]
        )


@dataclass(frozen=True)
class ThrustLimits:
    """Limits applied by the attitude/thrust extraction (48)-(54)."""

    tilt_max: float = math.radians(45.0)  # MPC_TILTMAX_AIR
    thrust_min_normalized: float = 0.08  # MPC_THR_MIN
    thrust_max_normalized: float = 1.0  # MPC_THR_MAX

    def __post_init__(self) -> None:
        if not 0.0 < self.tilt_max < math.pi / 2:
            raise ValueError(f"tilt_max must be in (0, pi/2), got {self.tilt_max}")
        if not 0.0 < self.thrust_min_normalized < self.thrust_max_normalized <= 1.0:
            raise ValueError("need 0 < thrust_min_normalized < thrust_max_normalized <= 1")


@dataclass(frozen=True)
class FormationGains:
    """Formation SMC (55)-(58): tau, eta1, eta2 per channel (longitudinal, lateral, heading)."""

    tau: tuple[float, float, float] = field(default=(1.5, 1.5, 0.5), metadata={"gt": 0.0})
    eta1: tuple[float, float, float] = field(default=(0.1, 0.1, 0.075), metadata={"ge": 0.0})
    eta2: tuple[float, float, float] = field(default=(0.05, 0.05, 0.02), metadata={"ge": 0.0})

    def pack(self) -> np.ndarray:
        return np.array([self.tau, self.eta1, self.eta2], dtype=float)


@dataclass(frozen=True)
class UgvParams:
    """Unicycle robot of ref. [52] (Martins et al. 2008, identified Pioneer 3-DX), (70)-(71)."""

    theta: tuple[float, float, float, float, float, float] = (
        0.24089, 0.2424, -0.00093603, 0.99629, -0.0037256, 1.0915,
    )
    # m, "a": the controlled point ahead of the wheel axle (docs/control.md)
    point_offset: float = field(default=0.5, metadata={"gt": 0.0, "le": 10.0})
    # m/s on the reference input u_r (the paper sets none)
    speed_max: float = field(default=1.0e3, metadata={"gt": 0.0})
    yaw_rate_max: float = field(default=1.0e3, metadata={"gt": 0.0})  # rad/s on omega_r

    def pack(self) -> np.ndarray:
        return np.array([*self.theta, self.point_offset, self.speed_max, self.yaw_rate_max])


@dataclass(frozen=True)
class UgvGains:
    """Kinematic controller (72) and dynamic compensation (74); values are ours (documented)."""

    k_x: float = field(default=2.0, metadata={"ge": 0.0})
    k_y: float = field(default=2.0, metadata={"ge": 0.0})
    l_x: float = field(default=3.0, metadata={"gt": 0.0})  # m/s saturation of the kinematic correction
    l_y: float = field(default=3.0, metadata={"gt": 0.0})
    k_u: float = field(default=6.0, metadata={"ge": 0.0})
    k_w: float = field(default=6.0, metadata={"ge": 0.0})
    l_u: float = field(default=4.0, metadata={"gt": 0.0})
    l_w: float = field(default=4.0, metadata={"gt": 0.0})

    def pack(self) -> np.ndarray:
        return np.array([self.k_x, self.k_y, self.l_x, self.l_y, self.k_u, self.k_w, self.l_u, self.l_w])


# --- gain sets ----------------------------------------------------------------------------------

# Table 2 position/altitude rows under our reading (docs/control.md, "paper gains"):
# - the roles of k9/k10 (k11/k12) are swapped: k10 = 1000 weighs e and k9 = 60 weighs e';
# - the terminal terms get the guard band at which their slope at e = 0 is at most k_e: narrower
#   bands make the discrete loops chatter into the thrust limits;
# - the altitude loop's kd7 = 300 term is discretised implicitly (smc.implicit_sqrt_term);
# - (69) adapts on the normalised surface S / k_ed, with zeta1, zeta2 scaled by
#   ZETA_SCALE_PAPER = 1.5 (1.0 leaves the leader's e_Y at 45 s at 11.9 mm; docs list the scan).
ZETA_SCALE_PAPER = 1.5
TABLE2_POSITION = PositionGains(
    x=AxisGains(k_e=1000.0, k_ed=60.0, k_term=150.0, gamma=0.45, kd_sqrt=2.5, kd_int=180.0, zeta=1.5),
    y=AxisGains(k_e=1000.0, k_ed=60.0, k_term=85.0, gamma=0.45, kd_sqrt=2.5, kd_int=5.0, zeta=2.5),
    z=AxisGains(k_e=97.0, k_ed=1.0, k_term=25.0, gamma=0.45, kd_sqrt=300.0, kd_int=1.5),
)
PAPER_POSITION = PositionGains(
    x=dataclasses.replace(TABLE2_POSITION.x.guard_for_slope(1.0), zeta=TABLE2_POSITION.x.zeta * ZETA_SCALE_PAPER),
    y=dataclasses.replace(TABLE2_POSITION.y.guard_for_slope(1.0), zeta=TABLE2_POSITION.y.zeta * ZETA_SCALE_PAPER),
    z=dataclasses.replace(TABLE2_POSITION.z.guard_for_slope(1.0), implicit=True),
)

# Table 2 attitude rows; the terminal terms get the guard at which they at most double the slope
# of the linear surface at e = 0 (roll 5.2 rad, pitch 2.1 rad, yaw 0.65 rad): with k21 = 500 and
# gamma = 0.25 a narrower band makes the 1 kHz loop chatter at the rotor limits.
TABLE2_ATTITUDE = AttitudeGains()
PAPER_ATTITUDE = AttitudeGains(
    roll=TABLE2_ATTITUDE.roll.guard_for_slope(1.0),
    pitch=TABLE2_ATTITUDE.pitch.guard_for_slope(1.0),
    yaw=TABLE2_ATTITUDE.yaw.guard_for_slope(1.0),
)

# Our set for discrete time (100 Hz companion, tens of ms of link delay), docs/control.md
# "tuned gains": Moreno's generalised super twisting (a linear reaching term kd_lin) gives the
# sliding variable the damping that the adaptive loop (69) alone leaves marginal; each position
# axis places its linear part at a triple pole (s + 3)^3: k_e = 3, kd_lin = 6, zeta = 9.  The
# onboard attitude loop gets the same structure at (s + 60)(s + 120) with a yaw loop that stays
# within the small yaw authority of the rotors.
_TUNED_POSITION_AXIS = AxisGains(
    k_e=3.0, k_ed=1.0, k_term=1.5, gamma=0.5, kd_sqrt=1.0, kd_int=2.0, kd_lin=6.0, zeta=9.0, implicit=True,
).guard_for_slope(1.0)
TUNED_POSITION = PositionGains(x=_TUNED_POSITION_AXIS, y=_TUNED_POSITION_AXIS, z=_TUNED_POSITION_AXIS)
# No roll/pitch error clamp (e_max = 0): 0.05 rad makes 50 deg tilt steps flyable but costs the
# follower loops their margin at 20-30 ms of link delay (docs/control.md, "Saturation and anti-windup").
_TUNED_TILT_AXIS = AxisGains(
    k_e=60.0, k_ed=1.0, k_term=30.0, gamma=0.5, kd_sqrt=10.0, kd_int=5.0, kd_lin=120.0, implicit=True,
).guard_for_slope(1.0)
TUNED_ATTITUDE = AttitudeGains(
    roll=_TUNED_TILT_AXIS,
    pitch=_TUNED_TILT_AXIS,
    yaw=AxisGains(k_e=4.0, k_ed=1.0, k_term=2.0, gamma=0.5, kd_sqrt=2.0, kd_int=0.5, kd_lin=8.0, implicit=True,
                  v_limit=2.0).guard_for_slope(1.0),
)


@dataclass(frozen=True)
class GainSet:
    position: PositionGains
    attitude: AttitudeGains
    pid: PidGains = field(default_factory=PidGains)
    formation: FormationGains = field(default_factory=FormationGains)
    ugv: UgvGains = field(default_factory=UgvGains)


GAIN_SETS: dict[str, GainSet] = {
    "paper": GainSet(position=PAPER_POSITION, attitude=PAPER_ATTITUDE),
    "tuned": GainSet(position=TUNED_POSITION, attitude=TUNED_ATTITUDE),
}
