"""Telemetry: state, ESC speeds, status counters, text and debug values.

These carry no sender: a link accepts them from the one component it listens to, and they go
out with the encoder's own ids.
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.core.frames import AttitudeFRD, LocalPositionNED


@dataclass(frozen=True)
class StampedAttitude:
    """ATTITUDE (#30) with its ``time_boot_ms`` (vehicle clock, ms); angles and rates are
    validated on decoding (finite, roll/yaw +-pi, pitch +-pi/2, rates 100 rad/s)."""

    time_boot_ms: int
    attitude: AttitudeFRD


@dataclass(frozen=True)
class StampedPosition:
    """LOCAL_POSITION_NED (#32) with its ``time_boot_ms`` (vehicle clock, ms); validated on
    decoding (finite, position 1000 km, velocity 1 km/s)."""

    time_boot_ms: int
    position: LocalPositionNED


@dataclass(frozen=True)
class EscStatus:
    """ESC_STATUS (#291): rotor speeds of ESCs ``index`` .. ``index + 3``, RPM, at
    ``time_usec`` (us).

    Slot j is the ESC on actuator output ``index + j``: with ``daemon.motor_channels`` the
    speed of motor i+1 is in slot ``motor_channels[i] - index``.
    """

    time_usec: int
    rpm: tuple[int, int, int, int]
    index: int = 0


@dataclass(frozen=True)
class SysStatus:
    """SYS_STATUS (#1): the emulator's counters ride in the error fields (each <= 65535).

    Attributes:
        errors_comm: bad frames received.
        errors_count1: motor commands refused as invalid (non-finite, out of range, group).
        errors_count2: motor commands refused while disarmed or in failsafe.
        errors_count3: messages ignored as not addressed to the vehicle, or stale.
        errors_count4: lockstep steps advanced without a matching command.
    """

    errors_comm: int
    errors_count1: int
    errors_count2: int
    errors_count3: int
    errors_count4: int


@dataclass(frozen=True)
class StatusText:
    """STATUSTEXT (#253): MAV_SEVERITY (0..7) and at most 50 printable characters."""

    severity: int
    text: str


@dataclass(frozen=True)
class DebugVect:
    """DEBUG_VECT (#250): a named 3-vector (the daemon's ``mpc``: solve ms, slack, rung).

    Attributes:
        name: at most 10 ASCII characters.
        time_usec: stamp, us.
        x, y, z: the values.
    """

    name: str
    time_usec: int
    x: float
    y: float
    z: float


@dataclass(frozen=True)
class NamedValueFloat:
    """NAMED_VALUE_FLOAT (#251): ``name`` (at most 10 characters) = ``value`` at
    ``time_boot_ms`` (ms)."""

    time_boot_ms: int
    name: str
    value: float


__all__ = [
    "DebugVect",
    "EscStatus",
    "NamedValueFloat",
    "StampedAttitude",
    "StampedPosition",
    "StatusText",
    "SysStatus",
]
