"""HEARTBEAT (#0): who a component is and what state it is in."""

from __future__ import annotations

from dataclasses import dataclass

from offboard.mavlink.messages.enums import MAV_MODE_FLAG_SAFETY_ARMED
from offboard.mavlink.messages.peer import Peer


@dataclass(frozen=True)
class Heartbeat:
    """A HEARTBEAT.

    Attributes:
        source: the component it is about (the frame header's ids).
        mav_type: MAV_TYPE.
        autopilot: MAV_AUTOPILOT.
        base_mode: MAV_MODE_FLAG bits.
        custom_mode: autopilot-specific mode.
        system_status: MAV_STATE (validated on decoding).
    """

    source: Peer
    mav_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def armed(self) -> bool:
        """MAV_MODE_FLAG_SAFETY_ARMED is set."""
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)


__all__ = ["Heartbeat"]
