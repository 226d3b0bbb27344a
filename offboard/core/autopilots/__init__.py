"""Autopilot adapters: one module per firmware behind :class:`~.base.AutopilotAdapter`.

:func:`adapter_for` picks one from HEARTBEAT.autopilot; an autopilot none of them knows is
refused (None).
"""

from __future__ import annotations

from collections.abc import Collection

from offboard.core.autopilots.ardupilot import ArduPilotAutopilot
from offboard.core.autopilots.base import (
    OUTPUT_MODES,
    AutopilotAdapter,
    OutputMode,
    ParamReadings,
    ParamSpec,
    Refusal,
    VehicleCommand,
    VehicleStatus,
)
from offboard.core.autopilots.generic import GenericAutopilot
from offboard.core.autopilots.px4 import Px4Autopilot
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_GENERIC,
    MAV_AUTOPILOT_PX4,
)


def adapter_for(
    autopilot: int, generic_autopilots: Collection[int] = (MAV_AUTOPILOT_GENERIC,)
) -> AutopilotAdapter | None:
    """The adapter for a HEARTBEAT.autopilot (MAV_AUTOPILOT), or None (refused).

    Args:
        autopilot: the vehicle's HEARTBEAT.autopilot.
        generic_autopilots: values that take the generic per-motor convention
            (``link.motor_command_autopilots``); they win over PX4 and ArduPilot.
    """
    if autopilot in generic_autopilots:
        return GenericAutopilot()
    if autopilot == MAV_AUTOPILOT_PX4:
        return Px4Autopilot()
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ArduPilotAutopilot()
    return None


__all__ = [
    "OUTPUT_MODES",
    "ArduPilotAutopilot",
    "AutopilotAdapter",
    "GenericAutopilot",
    "OutputMode",
    "ParamReadings",
    "ParamSpec",
    "Px4Autopilot",
    "Refusal",
    "VehicleCommand",
    "VehicleStatus",
    "adapter_for",
]
