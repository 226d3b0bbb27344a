"""What the session reads from the vehicle's HEARTBEAT and asks of its autopilot, pure.

:class:`VehicleStatus` is the decoded HEARTBEAT; the adapters of
:mod:`offboard.core.autopilots` know how each autopilot shows its modes and which
COMMAND_LONGs ask it to arm, land, hold or follow offboard commands again;
:class:`GenericAutopilot` is the emulator's. The session decides when; they only say how.
"""

from __future__ import annotations

from offboard.core.autopilots.base import (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    AutopilotAdapter,
    VehicleCommand,
    VehicleStatus,
)
from offboard.core.autopilots.generic import GenericAutopilot

__all__ = [
    "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
    "AutopilotAdapter",
    "GenericAutopilot",
    "VehicleCommand",
    "VehicleStatus",
]
