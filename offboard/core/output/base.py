"""What an output encoder gives: the value the daemon sends each tick (plain data, pure).

The controller commands rotor speeds (rad/s); what goes to the vehicle depends on what its
autopilot takes (:mod:`offboard.core.autopilots`): per-motor controls
(:class:`MotorControls`, SET_ACTUATOR_CONTROL_TARGET) or body rates and a normalised thrust
(:class:`RateSetpoint`, SET_ATTITUDE_TARGET type_mask 128). An encoder, one per output mode,
turns the controller's command (and what the mode needs: the state it acted on) into it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from offboard.core.autopilots.base import OutputMode
from offboard.core.model import FloatArray


@dataclass(frozen=True)
class MotorControls:
    """SET_ACTUATOR_CONTROL_TARGET's payload.

    Attributes:
        group_mlx: the convention (0 actuator 0..1, 2 motor speed rad/s).
        controls: the 8 controls, ``controls[channel]`` for each motor.
    """

    group_mlx: int
    controls: tuple[float, ...]


@dataclass(frozen=True)
class RateSetpoint:
    """SET_ATTITUDE_TARGET's payload with the attitude ignored (type_mask 128).

    Attributes:
        body_rates_frd_rad_s: roll, pitch, yaw rates about the FRD body axes, rad/s.
        thrust: normalised collective thrust, 0..1.
    """

    body_rates_frd_rad_s: tuple[float, float, float]
    thrust: float


Setpoint = MotorControls | RateSetpoint
"""What one tick sends."""


class OutputEncoder(Protocol):
    """One output mode's conversion (module docstring)."""

    @property
    def mode(self) -> OutputMode:
        """The output mode."""
        ...

    def idle(self) -> Setpoint:
        """What to send disarmed and while arming on the ground (no thrust)."""
        ...

    def hover(self) -> Setpoint | None:
        """What to send while arming in the air (hover), or None if unknown yet."""
        ...

    def control(self, u_rad_s: FloatArray, state: FloatArray) -> Setpoint | None:
        """The controller's command ``u_rad_s`` (rotor speeds 1..4, rad/s), computed on the
        model-frame ``state`` (12, or 16 with rotor speeds: the state carried to the
        command's effect time); None if it cannot be encoded (nothing is sent)."""
        ...


__all__ = ["MotorControls", "OutputEncoder", "RateSetpoint", "Setpoint"]
