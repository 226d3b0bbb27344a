"""Quadrotor dynamics (the paper's classical model), hover trim and the linear prediction model.

Frames and conventions (README, 'Conventions'): world NWU (x forward, y left, z up), body
FLU, ZYX Euler angles. State ``xi = [x, xd, y, yd, z, zd, phi, phid, theta, thetad, psi,
psid]`` (m, m/s, rad, rad/s); input ``u = [W1, W2, W3, W4]`` rotor speeds in rad/s, motors
1 front, 2 right, 3 rear, 4 left; outputs ``y = [x, y, z, phi, theta, psi]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from offboard.config.schema import VehicleConfig

FloatArray = NDArray[np.float64]

N_STATES = 12
N_INPUTS = 4
N_OUTPUTS = 6
N_ROTOR_STATES = N_STATES + N_INPUTS
"""States of the prediction model with rotor speeds as states: ``[xi, W1..W4]``."""

# State indices.
X, XD, Y, YD, Z, ZD, PHI, PHID, THETA, THETAD, PSI, PSID = range(N_STATES)
OUTPUT_STATE_INDEX = (X, Y, Z, PHI, THETA, PSI)
"""State index of each output y = [x, y, z, phi, theta, psi]."""


@dataclass(frozen=True)
class VehicleParams:
    """Numeric vehicle parameters in SI units, as the dynamics use them.

    Attributes:
        mass_kg: m.
        gravity_m_s2: g.
        ixx_kg_m2, iyy_kg_m2, izz_kg_m2: principal inertias.
        arm_length_m: L, rotor centre to body centre.
        thrust_coefficient_n_s2: b, thrust per rotor = b W^2.
        drag_coefficient_n_m_s2: d, reaction torque per rotor = d W^2.
        motor_min_rad_s, motor_max_rad_s: per-motor speed limits.
    """

    mass_kg: float
    gravity_m_s2: float
    ixx_kg_m2: float
    iyy_kg_m2: float
    izz_kg_m2: float
    arm_length_m: float
    thrust_coefficient_n_s2: float
    drag_coefficient_n_m_s2: float
    motor_min_rad_s: tuple[float, float, float, float]
    motor_max_rad_s: tuple[float, float, float, float]

    @classmethod
    def from_config(cls, vehicle: VehicleConfig) -> VehicleParams:
        """Build from the ``vehicle`` config section (RPM limits become rad/s)."""
        lo = vehicle.motor_min_rad_s
        hi = vehicle.motor_max_rad_s
        return cls(
            mass_kg=vehicle.mass_kg,
            gravity_m_s2=vehicle.gravity_m_s2,
            ixx_kg_m2=vehicle.inertia_kg_m2[0],
            iyy_kg_m2=vehicle.inertia_kg_m2[1],
            izz_kg_m2=vehicle.inertia_kg_m2[2],
            arm_length_m=vehicle.arm_length_m,
            thrust_coefficient_n_s2=vehicle.thrust_coefficient_n_s2,
            drag_coefficient_n_m_s2=vehicle.drag_coefficient_n_m_s2,
            motor_min_rad_s=(lo[0], lo[1], lo[2], lo[3]),
            motor_max_rad_s=(hi[0], hi[1], hi[2], hi[3]),
        )

    @property
    def hover_speed_rad_s(self) -> float:
        """Rotor speed at which four rotors carry the weight: sqrt(m g / (4 b))."""
        return float(
            np.sqrt(self.mass_kg * self.gravity_m_s2 / (4.0 * self.thrust_coefficient_n_s2))
        )

    @property
    def u_min_rad_s(self) -> FloatArray:
        """Per-motor lower limits as an array, rad/s."""
        return np.asarray(self.motor_min_rad_s, dtype=float)

    @property
    def u_max_rad_s(self) -> FloatArray:
        """Per-motor upper limits as an array, rad/s."""
        return np.asarray(self.motor_max_rad_s, dtype=float)


def dynamics(xi: FloatArray, omega_rad_s: FloatArray, p: VehicleParams) -> FloatArray:
    """Continuous-time state derivative d(xi)/dt of the classical quadrotor model.

    Args:
        xi: 12-vector state in the model frame.
        omega_rad_s: 4-vector of rotor speeds, rad/s (signs are irrelevant: forces go as W^2).
        p: vehicle parameters.

    Returns:
        The 12-vector d(xi)/dt.
    """
    w2 = np.square(omega_rad_s)
    thrust_n = p.thrust_coefficient_n_s2 * (w2[0] + w2[1] + w2[2] + w2[3])
    phi, phid, theta, thetad, psi, psid = (
        xi[PHI],
        xi[PHID],
        xi[THETA],
        xi[THETAD],
        xi[PSI],
        xi[PSID],
    )
    cphi, sphi = np.cos(phi), np.sin(phi)
    cth, sth = np.cos(theta), np.sin(theta)
    cpsi, spsi = np.cos(psi), np.sin(psi)
    a = thrust_n / p.mass_kg
    lb = p.arm_length_m * p.thrust_coefficient_n_s2
    out = np.empty(N_STATES)
    out[X] = xi[XD]
    out[XD] = (cphi * sth * cpsi + sphi * spsi) * a
    out[Y] = xi[YD]
    out[YD] = (cphi * sth * spsi - sphi * cpsi) * a
    out[Z] = xi[ZD]
    out[ZD] = -p.gravity_m_s2 + cphi * cth * a
    out[PHI] = phid
    out[PHID] = (thetad * psid * (p.iyy_kg_m2 - p.izz_kg_m2) + lb * (w2[3] - w2[1])) / p.ixx_kg_m2
    out[THETA] = thetad
    out[THETAD] = (phid * psid * (p.izz_kg_m2 - p.ixx_kg_m2) + lb * (w2[2] - w2[0])) / p.iyy_kg_m2
    out[PSI] = psid
    out[PSID] = p.drag_coefficient_n_m_s2 * (w2[0] - w2[1] + w2[2] - w2[3]) / p.izz_kg_m2
    return out


def hover_trim(p: VehicleParams, altitude_m: float = 10.0) -> tuple[FloatArray, FloatArray]:
    """The hover equilibrium (xi_bar, u_bar): level at ``altitude_m``, all rotors at hover speed."""
    xi_bar = np.zeros(N_STATES)
    xi_bar[Z] = altitude_m
    return xi_bar, np.full(N_INPUTS, p.hover_speed_rad_s)


def jacobians(
    xi: FloatArray, omega_rad_s: FloatArray, p: VehicleParams
) -> tuple[FloatArray, FloatArray]:
    """Analytic Jacobians (df/dxi, df/du) of :func:`dynamics` at (xi, u).

    Returns:
        ``(A_c, B_c)``, 12x12 and 12x4 continuous-time matrices.
    """
    w = np.asarray(omega_rad_s, dtype=float)
    w2 = np.square(w)
    b, m = p.thrust_coefficient_n_s2, p.mass_kg
    thrust_n = b * float(np.sum(w2))
    phi, phid, theta, thetad, psi, psid = (
        xi[PHI],
        xi[PHID],
        xi[THETA],
        xi[THETAD],
        xi[PSI],
        xi[PSID],
    )
    cphi, sphi = np.cos(phi), np.sin(phi)
    cth, sth = np.cos(theta), np.sin(theta)
    cpsi, spsi = np.cos(psi), np.sin(psi)
    ixx, iyy, izz = p.ixx_kg_m2, p.iyy_kg_m2, p.izz_kg_m2
    a = thrust_n / m

    ac = np.zeros((N_STATES, N_STATES))
    for pos, vel in ((X, XD), (Y, YD), (Z, ZD), (PHI, PHID), (THETA, THETAD), (PSI, PSID)):
        ac[pos, vel] = 1.0
    ac[XD, PHI] = (-sphi * sth * cpsi + cphi * spsi) * a
    ac[XD, THETA] = cphi * cth * cpsi * a
    ac[XD, PSI] = (-cphi * sth * spsi + sphi * cpsi) * a
    ac[YD, PHI] = (-sphi * sth * spsi - cphi * cpsi) * a
    ac[YD, THETA] = cphi * cth * spsi * a
    ac[YD, PSI] = (cphi * sth * cpsi + sphi * spsi) * a
    ac[ZD, PHI] = -sphi * cth * a
    ac[ZD, THETA] = -cphi * sth * a
    ac[PHID, THETAD] = psid * (iyy - izz) / ixx
    ac[PHID, PSID] = thetad * (iyy - izz) / ixx
    ac[THETAD, PHID] = psid * (izz - ixx) / iyy
    ac[THETAD, PSID] = phid * (izz - ixx) / iyy

    dthrust = 2.0 * b * w / m  # d(T/m)/dWi
    bc = np.zeros((N_STATES, N_INPUTS))
    bc[XD] = (cphi * sth * cpsi + sphi * spsi) * dthrust
    bc[YD] = (cphi * sth * spsi - sphi * cpsi) * dthrust
    bc[ZD] = cphi * cth * dthrust
    lb2 = 2.0 * p.arm_length_m * b
    bc[PHID, 1] = -lb2 * w[1] / ixx
    bc[PHID, 3] = lb2 * w[3] / ixx
    bc[THETAD, 0] = -lb2 * w[0] / iyy
    bc[THETAD, 2] = lb2 * w[2] / iyy
    d2 = 2.0 * p.drag_coefficient_n_m_s2 / izz
    bc[PSID] = d2 * w * np.array([1.0, -1.0, 1.0, -1.0])
    return ac, bc


def discretise_zoh(
    ac: FloatArray, bc: FloatArray, period_s: float
) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation: expm([[A, B], [0, 0]] Ts).

    Returns:
        ``(A, B)`` of x(k+1) = A x(k) + B u(k).
    """
    n, m = bc.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = ac
    block[:n, n:] = bc
    phi = scipy.linalg.expm(block * period_s)
    return phi[:n, :n], phi[:n, n:]


RATE_OUTPUT_STATE_INDEX = (PHID, THETAD)
"""State index of the optional rate outputs (roll and pitch rates, reference zero)."""


def output_matrix(n_states: int = N_STATES, rate_outputs: bool = False) -> FloatArray:
    """C of y = C xi, selecting [x, y, z, phi, theta, psi] (6 x ``n_states``), and with
    ``rate_outputs`` also [phid, thetad] (8 x ``n_states``)."""
    selected = OUTPUT_STATE_INDEX + (RATE_OUTPUT_STATE_INDEX if rate_outputs else ())
    c = np.zeros((len(selected), n_states))
    for row, col in enumerate(selected):
        c[row, col] = 1.0
    return c


@dataclass(frozen=True)
class ContinuousModel:
    """A continuous linear model x' = A_c (x - x_bar) + B_c (u - u_bar) about an operating point.

    With rotor speeds as states (``motor_time_constant_s > 0``) x is ``[xi, W]`` (16): each
    rotor follows its command through a first-order lag, W' = (u - W) / tau, and the rigid
    body sees the rotor speeds, not the commands.

    Attributes:
        ac, bc: n x n and n x 4 matrices.
        x_bar, u_bar: the operating point (state, rotor-speed command in rad/s).
        motor_time_constant_s: tau of the rotor lag, s (0: rotors follow their commands).
    """

    ac: FloatArray
    bc: FloatArray
    x_bar: FloatArray
    u_bar: FloatArray
    motor_time_constant_s: float

    @property
    def n_states(self) -> int:
        """12, or 16 with rotor states."""
        return int(self.ac.shape[0])

    def discretise(self, period_s: float) -> tuple[FloatArray, FloatArray]:
        """ZOH ``(A, B)`` over ``period_s`` (any length, a fraction of Ts included)."""
        return discretise_zoh(self.ac, self.bc, period_s)


def hover_model(
    p: VehicleParams, altitude_m: float = 10.0, motor_time_constant_s: float = 0.0
) -> ContinuousModel:
    """The Jacobians at hover, with rotor states when ``motor_time_constant_s`` > 0."""
    xi_bar, u_bar = hover_trim(p, altitude_m)
    ac, bc = jacobians(xi_bar, u_bar, p)
    if motor_time_constant_s <= 0.0:
        return ContinuousModel(ac, bc, xi_bar, u_bar, 0.0)
    n, m = N_STATES, N_INPUTS
    lag = 1.0 / motor_time_constant_s
    ac_rotor = np.zeros((n + m, n + m))
    ac_rotor[:n, :n] = ac
    ac_rotor[:n, n:] = bc  # the body sees the rotor speeds
    ac_rotor[n:, n:] = -lag * np.eye(m)
    bc_rotor = np.zeros((n + m, m))
    bc_rotor[n:] = lag * np.eye(m)
    return ContinuousModel(
        ac_rotor, bc_rotor, np.concatenate([xi_bar, u_bar]), u_bar, motor_time_constant_s
    )


@dataclass(frozen=True)
class LinearModel:
    """A discrete linear model x(k+1) = A x(k) + B u(k), y = C x, about an operating point.

    Attributes:
        a, b, c: the matrices (n x n, n x 4, 6 x n; n = 12, or 16 with rotor states).
        xi_bar, u_bar: the operating point (state, rotor speeds in rad/s).
        period_s: the sampling period Ts the model was discretised with.
    """

    a: FloatArray
    b: FloatArray
    c: FloatArray
    xi_bar: FloatArray
    u_bar: FloatArray
    period_s: float

    @property
    def n_states(self) -> int:
        """12, or 16 with rotor speeds as states."""
        return int(self.a.shape[0])


def linearise_hover(
    p: VehicleParams,
    period_s: float,
    altitude_m: float = 10.0,
    motor_time_constant_s: float = 0.0,
) -> LinearModel:
    """The derived prediction model: Jacobians at hover (rotor states if tau > 0), ZOH."""
    continuous = hover_model(p, altitude_m, motor_time_constant_s)
    a, b = continuous.discretise(period_s)
    return LinearModel(
        a=a,
        b=b,
        c=output_matrix(continuous.n_states),
        xi_bar=continuous.x_bar,
        u_bar=continuous.u_bar,
        period_s=period_s,
    )


# Paper eq. (4) as printed. The paper prints 11 rows of A: the phid row (index 7) is missing;
# PAPER_A_ROWS maps each printed row to our state index.
PAPER_A_PRINTED = np.array(
    [
        [1.0, 0.05, 0, 0, 0, 0, 0, 0, 0.0123, 0.0002, 0, 0],
        [0, 1.0, 0, 0, 0, 0, 0, 0, 0.4905, 0.0123, 0, 0],
        [0, 0, 1.0, 0.05, 0, 0, -0.0123, -0.0002, 0, 0, 0, 0],
        [0, 0, 0, 1.0, 0, 0, -0.4905, -0.0123, 0, 0, 0, 0],
        [0, 0, 0, 0, 1.0, 0.05, 0, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, 0, 0, 1.0, 0.05, 0, 0, 0, 0],
        [0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0.05, 0, 0],
        [0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0, 0],
        [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0.05],
        [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0],
    ]
)
PAPER_A_ROWS = (0, 1, 2, 3, 4, 5, 6, 8, 9, 10, 11)
PAPER_B = np.array(
    [
        [0, 0, 0, 0],
        [-0.0002, 0, 0.0002, 0],
        [0, 0, 0, 0],
        [0, 0.0002, 0, -0.0002],
        [0.0001, 0.0001, 0.0001, 0.0001],
        [0.0021, 0.0021, 0.0021, 0.0021],
        [0, -0.0012, 0, 0.0012],
        [0, -0.0472, 0, 0.0472],
        [-0.0012, 0, 0.0012, 0],
        [-0.0472, 0, 0.0472, 0],
        [0, 0, 0, 0],
        [0.0001, -0.0001, 0.0001, -0.0001],
    ]
)


def paper_model(p: VehicleParams, altitude_m: float = 10.0) -> LinearModel:
    """The paper's printed (A, B) of eq. (4) as a prediction model (Ts = 0.05 s).

    The missing phid row of A is completed as phid(k+1) = phid(k), the only completion
    consistent with the printed phi row and the structure of the theta rows.
    """
    a = np.eye(N_STATES)
    a[list(PAPER_A_ROWS)] = PAPER_A_PRINTED
    xi_bar, u_bar = hover_trim(p, altitude_m)
    return LinearModel(
        a=a, b=PAPER_B.copy(), c=output_matrix(), xi_bar=xi_bar, u_bar=u_bar, period_s=0.05
    )
