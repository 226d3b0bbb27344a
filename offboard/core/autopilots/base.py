"""What every autopilot adapter is: the interface the vehicle session calls (pure).

An adapter knows how one firmware shows its modes in HEARTBEAT, which COMMAND_LONGs arm it,
land it, hold it, return it to offboard control and prepare it for an offboard flight (its
entry sequence), which output modes it takes, which parameters the daemon reads from it (and
how their integers are encoded), and what those parameters must be before an arm. It takes
numbers and returns :class:`VehicleCommand` values and verdicts; the session decides when.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal, Protocol

from offboard.mavlink.messages.enums import ARM_FORCE_MAGIC, MAV_CMD_COMPONENT_ARM_DISARM
from offboard.mavlink.params import ParamEncoding

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1

OutputMode = Literal["actuator", "motor_speed", "attitude_rate"]
"""What the daemon sends each tick: per-motor controls (``actuator`` 0..1, ``motor_speed``
rad/s, SET_ACTUATOR_CONTROL_TARGET) or body rates and thrust (SET_ATTITUDE_TARGET)."""
OUTPUT_MODES: tuple[OutputMode, ...] = ("actuator", "motor_speed", "attitude_rate")

Params7 = tuple[float, float, float, float, float, float, float]


@dataclass(frozen=True)
class VehicleStatus:
    """The vehicle's HEARTBEAT as the session reads it.

    Attributes:
        armed: MAV_MODE_FLAG_SAFETY_ARMED is set.
        custom_mode: the autopilot's mode number.
        system_status: MAV_STATE.
    """

    armed: bool
    custom_mode: int
    system_status: int


@dataclass(frozen=True)
class VehicleCommand:
    """A COMMAND_LONG for the vehicle.

    Attributes:
        command: MAV_CMD id.
        params: params 1..7.
        purpose: what it is for (``arm``, ``disarm``, ``land``, ``hold``, ``offboard``,
            ``arm_mode``: the mode an arm needs first).
    """

    command: int
    params: Params7
    purpose: str


def command_params(*values: float) -> Params7:
    """Params 1..7 from the leading ones (zeros after)."""
    p = [float(v) for v in values] + [0.0] * (7 - len(values))
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6])


def arm_command(arm: bool, force: bool = False) -> VehicleCommand:
    """COMPONENT_ARM_DISARM (param2 21196 forces), the same on every autopilot."""
    return VehicleCommand(
        MAV_CMD_COMPONENT_ARM_DISARM,
        command_params(1.0 if arm else 0.0, ARM_FORCE_MAGIC if force else 0.0),
        "arm" if arm else "disarm",
    )


@dataclass(frozen=True)
class ParamSpec:
    """A vehicle parameter the daemon reads.

    Attributes:
        name: the parameter's id (at most 16 characters).
        lo, hi: the values accepted (inclusive); outside them the value is refused, never used.
        required: arming waits for it (and is refused without it).
    """

    name: str
    lo: float
    hi: float
    required: bool = False

    def accepts(self, value: float) -> bool:
        """Whether ``value`` is a finite number within [lo, hi]."""
        return self.lo <= value <= self.hi  # NaN compares false: refused


@dataclass(frozen=True)
class ParamReadings:
    """What the daemon has read of the adapter's parameters.

    Attributes:
        values: the accepted values, by name (decoded, finite, within the spec's range).
        unavailable: names the vehicle did not answer after every try.
        refused: names whose value was outside the spec's range (the value, for the text).
    """

    values: Mapping[str, float] = field(default_factory=dict)
    unavailable: frozenset[str] = frozenset()
    refused: Mapping[str, float] = field(default_factory=dict)

    def pending(self, name: str) -> bool:
        """Still being read: neither a value, nor given up, nor refused."""
        return (
            name not in self.values and name not in self.unavailable and name not in (self.refused)
        )


Refusal = tuple[int, str]
"""(MAV_RESULT, text) of a refused arm."""


class AutopilotAdapter(Protocol):
    """One firmware's conventions (module docstring)."""

    @property
    def name(self) -> str:
        """Short name for logs and the GCS (``generic``, ``PX4``, ``ArduPilot``)."""
        ...

    @property
    def output_modes(self) -> tuple[OutputMode, ...]:
        """Output modes the vehicle takes; the first is what ``output_mode: auto`` picks."""
        ...

    @property
    def param_encoding(self) -> ParamEncoding:
        """How its PARAM_VALUE carries integers."""
        ...

    @property
    def parameters(self) -> tuple[ParamSpec, ...]:
        """The parameters to read."""
        ...

    @property
    def entry_stream_s(self) -> float:
        """The shortest setpoint stream before the entry sequence starts, s."""
        ...

    def in_failsafe(self, status: VehicleStatus) -> bool:
        """The vehicle's own failsafe has it."""
        ...

    def lost_commands(self, status: VehicleStatus) -> bool:
        """The vehicle is in its command-loss failsafe (the daemon's commands stopped)."""
        ...

    def flies_itself(self, status: VehicleStatus) -> bool:
        """The vehicle ignores offboard commands (its failsafe, a land or hold mode)."""
        ...

    def crashed(self, status: VehicleStatus) -> bool:
        """The vehicle reports a crash."""
        ...

    def follows_offboard(self, status: VehicleStatus) -> bool:
        """The vehicle follows offboard commands (its offboard mode, not in failsafe)."""
        ...

    def mode_name(self, status: VehicleStatus) -> str:
        """The mode's name, for logs and the GCS."""
        ...

    def arm(self, arm: bool, force: bool = False) -> VehicleCommand:
        """The arm (or disarm) command."""
        ...

    def land(self) -> VehicleCommand:
        """Land by itself."""
        ...

    def hold(self) -> VehicleCommand:
        """Hold its position by itself."""
        ...

    def offboard(self) -> VehicleCommand:
        """Follow offboard commands again."""
        ...

    def arm_mode(self) -> VehicleCommand | None:
        """The mode command an arm needs first (purpose ``arm_mode``), or None."""
        ...

    def offboard_mode(self) -> int:
        """HEARTBEAT.custom_mode once it follows offboard commands."""
        ...

    def hover_throttle(self, readings: ParamReadings, configured: float | None) -> float | None:
        """The normalised thrust that hovers: read from the vehicle, else ``configured``
        (None: unknown, or not needed by its output modes)."""
        ...

    def arm_refusal(self, readings: ParamReadings, configured: float | None) -> Refusal | None:
        """Why its parameters forbid an arm now (None: they allow it)."""
        ...


__all__ = [
    "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
    "OUTPUT_MODES",
    "AutopilotAdapter",
    "OutputMode",
    "ParamReadings",
    "ParamSpec",
    "Params7",
    "Refusal",
    "VehicleCommand",
    "VehicleStatus",
    "arm_command",
    "command_params",
]
