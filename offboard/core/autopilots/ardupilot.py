"""ArduPilot Copter (MAV_AUTOPILOT_ARDUPILOTMEGA): GUIDED_NOGPS, body-rate setpoints.

Copter takes SET_ATTITUDE_TARGET in GUIDED and GUIDED_NOGPS. The daemon's thrust is a
throttle only with GUID_OPTIONS bit 3 (8) set (else Copter reads it as a climb-rate demand),
and it is already the collective the model wants, so Copter must not divide it by cos(tilt)
again: ATC_ANGLE_BOOST must be 0. Both are checked before an arm, and the refusal names the
parameter and the value to set (ArduPilot's defaults, 0 and 1, are refused). The entry
sequence: DO_SET_MODE GUIDED_NOGPS (1, 20), then arm; no stream is needed first. Without
setpoints for GUID_TIMEOUT it levels with zero climb rate and stays in the mode. Integer
parameters are cast.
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
from offboard.core.autopilots.checks import hover_refusal, required_refusal
from offboard.core.autopilots.checks import hover_throttle as read_hover_throttle
from offboard.mavlink.ardupilot_modes import OFFBOARD_MODES, CopterMode, copter_mode_name
from offboard.mavlink.messages.enums import (
    MAV_CMD_DO_SET_MODE,
    MAV_RESULT_DENIED,
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
)
from offboard.mavlink.params import ParamEncoding

HOVER_PARAM = "MOT_THST_HOVER"
GUID_OPTIONS = "GUID_OPTIONS"
ANGLE_BOOST = "ATC_ANGLE_BOOST"
GUID_TIMEOUT = "GUID_TIMEOUT"
THRUST_IS_THROTTLE = 8
"""GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET's thrust is a throttle, not a climb rate."""


def _set_mode(mode: int, purpose: str) -> VehicleCommand:
    return VehicleCommand(
        MAV_CMD_DO_SET_MODE, command_params(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode), purpose
    )


class ArduPilotAutopilot:
    """ArduPilot Copter (module docstring)."""

    name = "ArduPilot"
    output_modes: tuple[OutputMode, ...] = ("attitude_rate",)
    param_encoding: ParamEncoding = "cast"
    parameters: tuple[ParamSpec, ...] = (
        ParamSpec(HOVER_PARAM, 0.01, 0.99),
        ParamSpec(GUID_OPTIONS, 0.0, 2.0**31 - 1, required=True),
        ParamSpec(ANGLE_BOOST, -128.0, 127.0, required=True),
        ParamSpec(GUID_TIMEOUT, 0.0, 60.0),
    )
    entry_stream_s = 0.0

    def in_failsafe(self, status: VehicleStatus) -> bool:
        """MAV_STATE_CRITICAL: one of its failsafes has it."""
        return status.system_status == MAV_STATE_CRITICAL

    def lost_commands(self, status: VehicleStatus) -> bool:
        """False: without setpoints it levels and stays in its mode (GUID_TIMEOUT)."""
        return False

    def flies_itself(self, status: VehicleStatus) -> bool:
        """Any mode but GUIDED / GUIDED_NOGPS, or a failsafe."""
        return status.custom_mode not in OFFBOARD_MODES or self.in_failsafe(status)

    def crashed(self, status: VehicleStatus) -> bool:
        """MAV_STATE_EMERGENCY."""
        return status.system_status == MAV_STATE_EMERGENCY

    def follows_offboard(self, status: VehicleStatus) -> bool:
        """GUIDED or GUIDED_NOGPS and not in failsafe."""
        return status.custom_mode in OFFBOARD_MODES and not self.in_failsafe(status)

    def mode_name(self, status: VehicleStatus) -> str:
        """``guided_nogps``, ``land`` ..."""
        return copter_mode_name(status.custom_mode)

    def arm(self, arm: bool, force: bool = False) -> VehicleCommand:
        """COMPONENT_ARM_DISARM (param2 21196 forces)."""
        return arm_command(arm, force)

    def land(self) -> VehicleCommand:
        """DO_SET_MODE LAND (1, 9)."""
        return _set_mode(CopterMode.LAND, "land")

    def hold(self) -> VehicleCommand:
        """DO_SET_MODE LOITER (1, 5)."""
        return _set_mode(CopterMode.LOITER, "hold")

    def offboard(self) -> VehicleCommand:
        """DO_SET_MODE GUIDED_NOGPS (1, 20)."""
        return _set_mode(CopterMode.GUIDED_NOGPS, "offboard")

    def arm_mode(self) -> VehicleCommand:
        """DO_SET_MODE GUIDED_NOGPS (1, 20), before the arm."""
        return _set_mode(CopterMode.GUIDED_NOGPS, "arm_mode")

    def offboard_mode(self) -> int:
        """GUIDED_NOGPS (20)."""
        return int(CopterMode.GUIDED_NOGPS)

    def hover_throttle(self, readings: ParamReadings, configured: float | None) -> float | None:
        """MOT_THST_HOVER, else ``configured`` once the vehicle did not answer."""
        return read_hover_throttle(readings, HOVER_PARAM, configured)

    def arm_refusal(self, readings: ParamReadings, configured: float | None) -> Refusal | None:
        """GUID_OPTIONS and ATC_ANGLE_BOOST read and right, and the hover throttle known."""
        missing = required_refusal(readings, self.parameters)
        if missing is not None:
            return missing
        boost = int(readings.values[ANGLE_BOOST])
        if boost != 0:
            return MAV_RESULT_DENIED, f"arm refused: {ANGLE_BOOST} is {boost}, set 0"
        options = int(readings.values[GUID_OPTIONS])
        if not options & THRUST_IS_THROTTLE:
            wanted = options | THRUST_IS_THROTTLE
            return MAV_RESULT_DENIED, f"arm refused: {GUID_OPTIONS} is {options}, set {wanted}"
        return hover_refusal(readings, HOVER_PARAM, configured)


__all__ = [
    "ANGLE_BOOST",
    "GUID_OPTIONS",
    "GUID_TIMEOUT",
    "HOVER_PARAM",
    "THRUST_IS_THROTTLE",
    "ArduPilotAutopilot",
]
