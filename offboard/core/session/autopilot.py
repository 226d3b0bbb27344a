"""What the session reads from the vehicle's HEARTBEAT and asks of its autopilot, pure.

:class:`VehicleStatus` is the decoded HEARTBEAT; :class:`GenericAutopilot` knows how the
generic (emulated) autopilot shows its modes and which COMMAND_LONGs ask it to arm, land,
hold or follow offboard commands again. The session decides when; this module only says how.
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.mavlink.generic_autopilot import (
    FAILSAFE_MODES,
    OWN_CONTROL_MODES,
    GenericMode,
    generic_mode_name,
)
from offboard.mavlink.messages.enums import (
    ARM_FORCE_MAGIC,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
)

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1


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
        purpose: what it is for (``arm``, ``disarm``, ``land``, ``hold``, ``offboard``).
    """

    command: int
    params: tuple[float, float, float, float, float, float, float]
    purpose: str


def _params(*values: float) -> tuple[float, float, float, float, float, float, float]:
    p = [float(v) for v in values] + [0.0] * (7 - len(values))
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6])


class GenericAutopilot:
    """The generic autopilot of ``offboard-sim`` (:mod:`offboard.mavlink.generic_autopilot`)."""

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
        return VehicleCommand(
            MAV_CMD_COMPONENT_ARM_DISARM,
            _params(1.0 if arm else 0.0, ARM_FORCE_MAGIC if force else 0.0),
            "arm" if arm else "disarm",
        )

    def land(self) -> VehicleCommand:
        """Land by itself (NAV_LAND)."""
        return VehicleCommand(MAV_CMD_NAV_LAND, _params(), "land")

    def hold(self) -> VehicleCommand:
        """Hold its position by itself (NAV_LOITER_UNLIM)."""
        return VehicleCommand(MAV_CMD_NAV_LOITER_UNLIM, _params(), "hold")

    def offboard(self) -> VehicleCommand:
        """Follow offboard commands again (DO_SET_MODE custom OFFBOARD)."""
        return VehicleCommand(
            MAV_CMD_DO_SET_MODE,
            _params(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(GenericMode.OFFBOARD)),
            "offboard",
        )


__all__ = ["GenericAutopilot", "VehicleCommand", "VehicleStatus"]
