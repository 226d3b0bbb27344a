"""The generic autopilot of ``offboard-sim`` (:mod:`offboard.mavlink.generic_autopilot`).

It takes per-motor commands (SET_ACTUATOR_CONTROL_TARGET), arms on COMPONENT_ARM_DISARM
without a mode change first, and has no parameters the daemon needs.
"""

from __future__ import annotations

from offboard.core.autopilots.base import (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    OutputMode,
    ParamReadings,
    ParamSpec,
    Refusal,
    VehicleCommand,
    VehicleStatus,
    arm_command,
    command_params,
)
from offboard.mavlink.generic_autopilot import (
    FAILSAFE_MODES,
    OWN_CONTROL_MODES,
    GenericMode,
    generic_mode_name,
)
from offboard.mavlink.messages.enums import (
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
)
from offboard.mavlink.params import ParamEncoding


class GenericAutopilot:
    """The emulator's generic autopilot (module docstring)."""

    name = "generic"
    output_modes: tuple[OutputMode, ...] = ("actuator", "motor_speed")
    param_encoding: ParamEncoding = "cast"
    parameters: tuple[ParamSpec, ...] = ()
    entry_stream_s = 0.0

    def in_failsafe(self, status: VehicleStatus) -> bool:
        """The vehicle's own failsafe has it (mode or MAV_STATE_CRITICAL)."""
        return status.custom_mode in FAILSAFE_MODES or status.system_status == MAV_STATE_CRITICAL

    def lost_commands(self, status: VehicleStatus) -> bool:
        """The vehicle is in its command-loss failsafe (the daemon's commands stopped)."""
        return status.custom_mode == GenericMode.FAILSAFE_LAND

    def flies_itself(self, status: VehicleStatus) -> bool:
        """The vehicle ignores offboard commands: its failsafe, or a land / hold mode."""
        return status.custom_mode in OWN_CONTROL_MODES or self.in_failsafe(status)

    def crashed(self, status: VehicleStatus) -> bool:
        """The vehicle reports a crash (its CRASHED mode or MAV_STATE_EMERGENCY)."""
        return (
            status.custom_mode == GenericMode.CRASHED or status.system_status == MAV_STATE_EMERGENCY
        )

    def follows_offboard(self, status: VehicleStatus) -> bool:
        """The vehicle follows offboard commands (mode OFFBOARD, not in failsafe)."""
        return status.custom_mode == GenericMode.OFFBOARD and not self.in_failsafe(status)

    def mode_name(self, status: VehicleStatus) -> str:
        """The mode's name, for logs and the GCS."""
        return generic_mode_name(status.custom_mode)

    def arm(self, arm: bool, force: bool = False) -> VehicleCommand:
        """COMPONENT_ARM_DISARM (param2 21196 forces)."""
        return arm_command(arm, force)

    def land(self) -> VehicleCommand:
        """Land by itself (NAV_LAND)."""
        return VehicleCommand(MAV_CMD_NAV_LAND, command_params(), "land")

    def hold(self) -> VehicleCommand:
        """Hold its position by itself (NAV_LOITER_UNLIM)."""
        return VehicleCommand(MAV_CMD_NAV_LOITER_UNLIM, command_params(), "hold")

    def offboard(self) -> VehicleCommand:
        """Follow offboard commands again (DO_SET_MODE custom OFFBOARD)."""
        return VehicleCommand(
            MAV_CMD_DO_SET_MODE,
            command_params(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(GenericMode.OFFBOARD)),
            "offboard",
        )

    def arm_mode(self) -> VehicleCommand | None:
        """None: it arms in its OFFBOARD mode without being asked."""
        return None

    def offboard_mode(self) -> int:
        """GenericMode.OFFBOARD."""
        return int(GenericMode.OFFBOARD)

    def hover_throttle(self, readings: ParamReadings, configured: float | None) -> float | None:
        """None: per-motor commands need no hover throttle."""
        return None

    def arm_refusal(self, readings: ParamReadings, configured: float | None) -> Refusal | None:
        """None: nothing to check."""
        return None


__all__ = ["GenericAutopilot"]
