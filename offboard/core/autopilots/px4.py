"""PX4 (MAV_AUTOPILOT_PX4): OFFBOARD mode, body-rate setpoints, MPC_THR_HOVER.

PX4 takes no per-motor commands over MAVLink (SET_ACTUATOR_CONTROL_TARGET was removed before
v1.14); in OFFBOARD it takes SET_ATTITUDE_TARGET with body rates and thrust. It accepts the
switch to OFFBOARD only after a setpoint stream of about a second, so the entry sequence is:
stream (at least :data:`ENTRY_STREAM_S`), DO_SET_MODE OFFBOARD (1, 6, 0), then arm. Its
offboard-loss failsafe (after COM_OF_LOSS_T) switches to COM_OBL_RC_ACT's mode with
MAV_STATE_CRITICAL. Integer parameters are encoded bytewise.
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
from offboard.core.autopilots.checks import hover_refusal
from offboard.core.autopilots.checks import hover_throttle as read_hover_throttle
from offboard.mavlink.messages.enums import (
    MAV_CMD_DO_SET_MODE,
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
)
from offboard.mavlink.params import ParamEncoding
from offboard.mavlink.px4_modes import (
    OFFBOARD_MODE,
    Px4AutoMode,
    Px4MainMode,
    px4_mode_name,
    px4_modes,
)

ENTRY_STREAM_S = 1.2
"""Setpoints stream at least this long before DO_SET_MODE OFFBOARD (PX4 wants about 1 s
above 2 Hz), s."""
HOVER_PARAM = "MPC_THR_HOVER"
LOSS_TIMEOUT_PARAM = "COM_OF_LOSS_T"


def _set_mode(main: int, sub: int, purpose: str) -> VehicleCommand:
    return VehicleCommand(
        MAV_CMD_DO_SET_MODE,
        command_params(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub),
        purpose,
    )


class Px4Autopilot:
    """PX4 (module docstring)."""

    name = "PX4"
    output_modes: tuple[OutputMode, ...] = ("attitude_rate",)
    param_encoding: ParamEncoding = "bytewise"
    parameters: tuple[ParamSpec, ...] = (
        ParamSpec(HOVER_PARAM, 0.01, 0.99),
        ParamSpec(LOSS_TIMEOUT_PARAM, 0.0, 60.0),
    )
    entry_stream_s = ENTRY_STREAM_S

    @staticmethod
    def _offboard(status: VehicleStatus) -> bool:
        return px4_modes(status.custom_mode)[0] == Px4MainMode.OFFBOARD

    def in_failsafe(self, status: VehicleStatus) -> bool:
        """MAV_STATE_CRITICAL: a failsafe (offboard loss among them) has it."""
        return status.system_status == MAV_STATE_CRITICAL

    def lost_commands(self, status: VehicleStatus) -> bool:
        """The offboard-loss failsafe: critical, and out of OFFBOARD (in COM_OBL_RC_ACT's mode)."""
        return self.in_failsafe(status) and not self._offboard(status)

    def flies_itself(self, status: VehicleStatus) -> bool:
        """Any mode but OFFBOARD, or a failsafe."""
        return not self._offboard(status) or self.in_failsafe(status)

    def crashed(self, status: VehicleStatus) -> bool:
        """MAV_STATE_EMERGENCY."""
        return status.system_status == MAV_STATE_EMERGENCY

    def follows_offboard(self, status: VehicleStatus) -> bool:
        """In OFFBOARD and not in failsafe."""
        return self._offboard(status) and not self.in_failsafe(status)

    def mode_name(self, status: VehicleStatus) -> str:
        """``offboard``, ``auto.land``, ``posctl`` ..."""
        return px4_mode_name(status.custom_mode)

    def arm(self, arm: bool, force: bool = False) -> VehicleCommand:
        """COMPONENT_ARM_DISARM (param2 21196 forces)."""
        return arm_command(arm, force)

    def land(self) -> VehicleCommand:
        """DO_SET_MODE AUTO.LAND (1, 4, 6)."""
        return _set_mode(Px4MainMode.AUTO, Px4AutoMode.LAND, "land")

    def hold(self) -> VehicleCommand:
        """DO_SET_MODE AUTO.LOITER (1, 4, 3)."""
        return _set_mode(Px4MainMode.AUTO, Px4AutoMode.LOITER, "hold")

    def offboard(self) -> VehicleCommand:
        """DO_SET_MODE OFFBOARD (1, 6, 0)."""
        return _set_mode(Px4MainMode.OFFBOARD, 0, "offboard")

    def arm_mode(self) -> VehicleCommand:
        """DO_SET_MODE OFFBOARD (1, 6, 0), before the arm."""
        return _set_mode(Px4MainMode.OFFBOARD, 0, "arm_mode")

    def offboard_mode(self) -> int:
        """OFFBOARD's custom_mode (6 << 16)."""
        return OFFBOARD_MODE

    def hover_throttle(self, readings: ParamReadings, configured: float | None) -> float | None:
        """MPC_THR_HOVER, else ``configured`` once the vehicle did not answer."""
        return read_hover_throttle(readings, HOVER_PARAM, configured)

    def arm_refusal(self, readings: ParamReadings, configured: float | None) -> Refusal | None:
        """Refused until the hover throttle is known (read, or configured as a fallback)."""
        return hover_refusal(readings, HOVER_PARAM, configured)


__all__ = ["ENTRY_STREAM_S", "HOVER_PARAM", "LOSS_TIMEOUT_PARAM", "Px4Autopilot"]
