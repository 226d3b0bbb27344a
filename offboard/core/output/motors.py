"""Per-motor output (``actuator``, ``motor_speed``): today's SET_ACTUATOR_CONTROL_TARGET.

The conversion is :func:`offboard.mavlink.motors.encode_controls` (``actuator``: 0..1 of each
motor's maximum speed; ``motor_speed``: rad/s), with ``controls[channel]`` for each motor.
"""

from __future__ import annotations

from collections.abc import Sequence

from offboard.core.autopilots.base import OutputMode
from offboard.core.model import FloatArray
from offboard.core.output.base import MotorControls
from offboard.errors import ConfigError
from offboard.mavlink.motors import OutputMode as MotorMode
from offboard.mavlink.motors import encode_controls, group_for_mode


class MotorEncoder:
    """Rotor speeds as per-motor controls.

    Args:
        mode: ``actuator`` or ``motor_speed``.
        channels: controls[] index of motors 1..4.
        motor_max_rad_s: maximum speed of motors 1..4, rad/s.
        hover_rad_s: hover-trim rotor speeds 1..4, rad/s.

    Raises:
        ConfigError: ``mode`` is not a per-motor mode.
    """

    def __init__(
        self,
        mode: OutputMode,
        channels: Sequence[int],
        motor_max_rad_s: Sequence[float],
        hover_rad_s: Sequence[float],
    ) -> None:
        if mode == "attitude_rate":
            raise ConfigError(f"{mode} is not a per-motor mode", key="daemon.output_mode")
        self._mode: OutputMode = mode
        self._motor_mode: MotorMode = "actuator" if mode == "actuator" else "motor_speed"
        self._channels = tuple(channels)
        self._motor_max = tuple(float(m) for m in motor_max_rad_s)
        self._group = group_for_mode(self._motor_mode)
        self._idle = self._encode([0.0] * 4)
        self._hover = self._encode([float(w) for w in hover_rad_s])

    @property
    def mode(self) -> OutputMode:
        """``actuator`` or ``motor_speed``."""
        return self._mode

    def _encode(self, omega_rad_s: Sequence[float]) -> MotorControls:
        controls = encode_controls(omega_rad_s, self._motor_mode, self._channels, self._motor_max)
        return MotorControls(self._group, tuple(controls))

    def idle(self) -> MotorControls:
        """All motors stopped."""
        return self._idle

    def hover(self) -> MotorControls:
        """Hover-trim speeds."""
        return self._hover

    def control(self, u_rad_s: FloatArray, state: FloatArray) -> MotorControls:
        """``u_rad_s`` as controls (the state is not needed)."""
        return self._encode(u_rad_s.tolist())


__all__ = ["MotorEncoder"]
