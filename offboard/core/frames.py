"""MAVLink NED/FRD <-> model NWU/FLU: the one place where frames are converted.

With D = diag(1, -1, -1) (README, 'Conventions')::

    x = x_ned,  y = -y_ned,  z = -z_ned          (velocities alike)
    phi = roll, theta = -pitch, psi = -yaw        (ZYX Euler angles)
    p' = p,     q' = -q,     r' = -r              (body rates, FRD -> FLU)

ATTITUDE carries body rates; the model's state holds Euler-angle rates, related by the
ZYX kinematic matrix W(phi, theta): [phid, thetad, psid] = W [p', q', r'].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from offboard.core.model import (
    N_STATES,
    PHI,
    PHID,
    PSI,
    PSID,
    THETA,
    THETAD,
    XD,
    YD,
    ZD,
    FloatArray,
    X,
    Y,
    Z,
)


@dataclass(frozen=True)
class AttitudeFRD:
    """ATTITUDE (#30) fields: Euler angles of FRD in NED (rad) and FRD body rates (rad/s)."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rollspeed_rad_s: float
    pitchspeed_rad_s: float
    yawspeed_rad_s: float


@dataclass(frozen=True)
class LocalPositionNED:
    """LOCAL_POSITION_NED (#32) fields: position (m) and velocity (m/s) in NED."""

    x_m: float
    y_m: float
    z_m: float
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float


def euler_rates_from_body_rates(
    phi_rad: float, theta_rad: float, pqr_flu_rad_s: FloatArray
) -> FloatArray:
    """[phid, thetad, psid] from FLU body rates [p, q, r] (ZYX kinematics).

    Singular at theta = +-90 deg, far outside any envelope this software flies.
    """
    sphi, cphi = math.sin(phi_rad), math.cos(phi_rad)
    cth, tth = math.cos(theta_rad), math.tan(theta_rad)
    p, q, r = (float(v) for v in pqr_flu_rad_s)
    return np.array(
        [p + sphi * tth * q + cphi * tth * r, cphi * q - sphi * r, (sphi * q + cphi * r) / cth]
    )


def body_rates_from_euler_rates(
    phi_rad: float, theta_rad: float, euler_rates_rad_s: FloatArray
) -> FloatArray:
    """FLU body rates [p, q, r] from [phid, thetad, psid] (inverse of the above)."""
    sphi, cphi = math.sin(phi_rad), math.cos(phi_rad)
    sth, cth = math.sin(theta_rad), math.cos(theta_rad)
    phid, thetad, psid = (float(v) for v in euler_rates_rad_s)
    return np.array(
        [phid - sth * psid, cphi * thetad + sphi * cth * psid, -sphi * thetad + cphi * cth * psid]
    )


def wrap_pi(angle_rad: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def state_from_mavlink(attitude: AttitudeFRD, position: LocalPositionNED) -> FloatArray:
    """The model-frame 12-vector state from ATTITUDE and LOCAL_POSITION_NED."""
    phi, theta, psi = attitude.roll_rad, -attitude.pitch_rad, -attitude.yaw_rad
    # euler_rates_from_body_rates inlined on scalars (the same operations in the same order:
    # the same bits), without its two small arrays: this runs on every state received
    p = float(attitude.rollspeed_rad_s)
    q = float(-attitude.pitchspeed_rad_s)
    r = float(-attitude.yawspeed_rad_s)
    sphi, cphi = math.sin(phi), math.cos(phi)
    cth, tth = math.cos(theta), math.tan(theta)
    phid = p + sphi * tth * q + cphi * tth * r
    thetad = cphi * q - sphi * r
    psid = (sphi * q + cphi * r) / cth
    xi = np.empty(N_STATES)
    xi[X], xi[XD] = position.x_m, position.vx_m_s
    xi[Y], xi[YD] = -position.y_m, -position.vy_m_s
    xi[Z], xi[ZD] = -position.z_m, -position.vz_m_s
    xi[PHI], xi[PHID] = phi, phid
    xi[THETA], xi[THETAD] = theta, thetad
    xi[PSI], xi[PSID] = psi, psid
    return xi


def mavlink_from_state(xi: FloatArray) -> tuple[AttitudeFRD, LocalPositionNED]:
    """ATTITUDE and LOCAL_POSITION_NED fields for a model-frame state (yaw wrapped to +-pi)."""
    phi, theta, psi = float(xi[PHI]), float(xi[THETA]), float(xi[PSI])
    p, q, r = body_rates_from_euler_rates(phi, theta, xi[[PHID, THETAD, PSID]])
    attitude = AttitudeFRD(
        roll_rad=phi,
        pitch_rad=-theta,
        yaw_rad=wrap_pi(-psi),
        rollspeed_rad_s=float(p),
        pitchspeed_rad_s=float(-q),
        yawspeed_rad_s=float(-r),
    )
    position = LocalPositionNED(
        x_m=float(xi[X]),
        y_m=float(-xi[Y]),
        z_m=float(-xi[Z]),
        vx_m_s=float(xi[XD]),
        vy_m_s=float(-xi[YD]),
        vz_m_s=float(-xi[ZD]),
    )
    return attitude, position


def ned_from_model_position(xyz_m: FloatArray) -> FloatArray:
    """A model-frame position (NWU) as NED, m."""
    return np.array([xyz_m[0], -xyz_m[1], -xyz_m[2]], dtype=float)


def model_from_ned_position(ned_m: FloatArray) -> FloatArray:
    """A NED position as model frame (NWU), m (the map is its own inverse)."""
    return ned_from_model_position(ned_m)


def ned_yaw_from_model(psi_rad: float) -> float:
    """The NED yaw (FRD heading, clockwise from north seen from above) of a model-frame psi
    (counter-clockwise about z up), rad; not wrapped, so a reference's turns are kept."""
    return -psi_rad


def model_yaw_from_ned(yaw_rad: float) -> float:
    """The model-frame psi of a NED yaw, rad (the inverse of :func:`ned_yaw_from_model`)."""
    return -yaw_rad
