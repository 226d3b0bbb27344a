"""SET_ATTITUDE_TARGET (#82): the setpoint real autopilots take from an offboard controller.

PX4 (OFFBOARD) and ArduPilot Copter (GUIDED, GUIDED_NOGPS) both take body rates (FRD, rad/s)
and a normalised collective thrust in it; ``type_mask`` says which fields to ignore. What a
setpoint means for the vehicle (which mode, which mask, thrust as throttle or as climb rate)
is the autopilot's business, not this value's.
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.mavlink.messages.peer import Peer

IGNORE_ROLL_RATE = 1
IGNORE_PITCH_RATE = 2
IGNORE_YAW_RATE = 4
IGNORE_THRUST = 64
IGNORE_ATTITUDE = 128
"""ATTITUDE_TARGET_TYPEMASK bits."""
BODY_RATES_MASK = IGNORE_ATTITUDE
"""Body rates and thrust, attitude ignored: what PX4 and ArduPilot take for rate control."""


@dataclass(frozen=True)
class AttitudeTarget:
    """SET_ATTITUDE_TARGET.

    Attributes:
        source: the commanding component.
        target: the commanded component.
        time_boot_ms: stamp, ms (by convention the time_boot_ms of the state it answers).
        type_mask: ATTITUDE_TARGET_TYPEMASK (bits set: fields ignored).
        q_wxyz: attitude quaternion, body FRD to NED (w, x, y, z).
        body_rates_frd_rad_s: roll, pitch, yaw rates about the FRD body axes, rad/s.
        thrust: normalised collective thrust, 0..1.
    """

    source: Peer
    target: Peer
    time_boot_ms: int
    type_mask: int
    q_wxyz: tuple[float, float, float, float]
    body_rates_frd_rad_s: tuple[float, float, float]
    thrust: float


__all__ = [
    "BODY_RATES_MASK",
    "IGNORE_ATTITUDE",
    "IGNORE_PITCH_RATE",
    "IGNORE_ROLL_RATE",
    "IGNORE_THRUST",
    "IGNORE_YAW_RATE",
    "AttitudeTarget",
]
