"""Wire conventions shared by the daemon and the emulator (pure: no pymavlink here).

Motor commands travel in SET_ACTUATOR_CONTROL_TARGET (#139), ``controls[channel]`` for each
motor, with ``motor_channels[i]`` the channel of motor i+1 (1 front, 2 right, 3 rear, 4 left).
``group_mlx`` says which convention the controls use:

* ``GROUP_ACTUATOR`` (0): normalised 0..1 of each motor's maximum speed
  (``vehicle.motor_max_rpm`` of the shared config);
* ``GROUP_MOTOR_SPEED`` (2): rotor speed in rad/s (an emulator-facing convention).

``time_usec`` carries the ``time_boot_ms`` (times 1000) of the state the command was
computed from, so that a lockstep emulator can match command to state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from offboard.errors import MessageError

GROUP_ACTUATOR = 0
GROUP_MOTOR_SPEED = 2
N_CONTROLS = 8

VEHICLE_COMPONENT_ID = 1
DAEMON_COMPONENT_ID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
CLI_SYSTEM_ID = 255
CLI_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER

OutputMode = Literal["actuator", "motor_speed"]


@dataclass(frozen=True)
class MotorCommand:
    """A decoded motor command.

    Attributes:
        stamp_us: ``time_usec`` of the message (the state's time_boot_ms * 1000).
        omega_rad_s: speeds of motors 1..4, rad/s.
    """

    stamp_us: int
    omega_rad_s: tuple[float, float, float, float]


def group_for_mode(mode: OutputMode) -> int:
    """The ``group_mlx`` that announces ``mode``."""
    return GROUP_ACTUATOR if mode == "actuator" else GROUP_MOTOR_SPEED


def encode_controls(
    omega_rad_s: Sequence[float],
    mode: OutputMode,
    channels: Sequence[int],
    motor_max_rad_s: Sequence[float],
) -> list[float]:
    """The 8 ``controls`` for motor speeds (rad/s) in the given convention."""
    controls = [0.0] * N_CONTROLS
    for motor, channel in enumerate(channels):
        value = float(omega_rad_s[motor])
        controls[channel] = value / motor_max_rad_s[motor] if mode == "actuator" else value
    return controls


def decode_controls(
    controls: Sequence[float],
    group_mlx: int,
    channels: Sequence[int],
    motor_max_rad_s: Sequence[float],
    stamp_us: int,
) -> MotorCommand:
    """Motor speeds from received ``controls``.

    Raises:
        MessageError: unknown group, a non-finite value, or a value outside 0..1 (actuator)
            or 0..max (motor speed, with 1 % headroom for rounding).
    """
    if group_mlx not in (GROUP_ACTUATOR, GROUP_MOTOR_SPEED):
        raise MessageError(f"unsupported group_mlx {group_mlx}")
    if len(controls) < N_CONTROLS:
        raise MessageError(f"expected {N_CONTROLS} controls, got {len(controls)}")
    omega: list[float] = []
    for motor, channel in enumerate(channels):
        value = float(controls[channel])
        if not math.isfinite(value):
            raise MessageError(f"motor {motor + 1}: non-finite control {value}")
        top = 1.0 if group_mlx == GROUP_ACTUATOR else motor_max_rad_s[motor]
        if value < 0.0 or value > top * 1.01:
            raise MessageError(f"motor {motor + 1}: control {value:.4g} outside 0..{top:.4g}")
        speed = value * motor_max_rad_s[motor] if group_mlx == GROUP_ACTUATOR else value
        omega.append(min(speed, motor_max_rad_s[motor]))
    return MotorCommand(stamp_us=stamp_us, omega_rad_s=(omega[0], omega[1], omega[2], omega[3]))
