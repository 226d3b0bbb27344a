"""The session's states as ground stations read them: standard modes, custom_mode, landed state.

One table, :data:`GCS_MODES`, says for each :class:`SessionState`

* its MAVLink standard mode (MAV_STANDARD_MODE: POSITION_HOLD, MISSION, LAND, TAKEOFF; the
  others are NON_STANDARD), for AVAILABLE_MODES, CURRENT_MODE and DO_SET_STANDARD_MODE;
* the PX4 main / sub mode it is closest to. PX4-speaking clients decode every HEARTBEAT
  ``custom_mode`` as PX4's ``px4_custom_mode`` (MAVSDK does so for any autopilot that is not
  ArduPilot, and from every component's HEARTBEAT that sets MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
* the MAV_LANDED_STATE of EXTENDED_SYS_STATE.

The daemon's HEARTBEAT ``custom_mode`` (:func:`heartbeat_custom_mode`)::

    bits  0..15   the session state's number (SESSION_MODE_NUMBERS, modes.py)
    bits 16..23   PX4 main mode  (px4_custom_mode.main_mode)
    bits 24..31   PX4 sub mode   (px4_custom_mode.sub_mode)

PX4's layout leaves the low 16 bits reserved, so a PX4 decoder reads the flight mode and
:func:`~offboard.core.session.modes.session_state_from_mode` reads the session state.
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.core.session.modes import SESSION_MODE_NUMBERS, SessionState
from offboard.mavlink.px4_modes import Px4AutoMode, Px4MainMode, px4_custom_mode

S = SessionState

MAV_STANDARD_MODE_NON_STANDARD = 0
MAV_STANDARD_MODE_POSITION_HOLD = 1
MAV_STANDARD_MODE_MISSION = 6
MAV_STANDARD_MODE_LAND = 7
MAV_STANDARD_MODE_TAKEOFF = 8

MAV_MODE_PROPERTY_NOT_USER_SELECTABLE = 2
"""AVAILABLE_MODES.properties: a mode the vehicle enters by itself, never on request."""

MAV_LANDED_STATE_UNDEFINED = 0
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2
MAV_LANDED_STATE_TAKEOFF = 3
MAV_LANDED_STATE_LANDING = 4

PX4_MAIN_OFFBOARD = int(Px4MainMode.OFFBOARD)
PX4_MAIN_AUTO = int(Px4MainMode.AUTO)
PX4_AUTO_READY = int(Px4AutoMode.READY)
PX4_AUTO_TAKEOFF = int(Px4AutoMode.TAKEOFF)
PX4_AUTO_LOITER = int(Px4AutoMode.LOITER)
PX4_AUTO_MISSION = int(Px4AutoMode.MISSION)
PX4_AUTO_LAND = int(Px4AutoMode.LAND)

SESSION_NUMBER_MASK = 0xFFFF
"""The bits of the daemon's custom_mode that hold the session state's number."""

IN_AIR_ABOVE_M = 0.3
"""Handed-over or failsafe: the vehicle counts as in the air above this height, m."""


@dataclass(frozen=True)
class GcsMode:
    """How one session state shows to ground stations.

    Attributes:
        standard_mode: MAV_STANDARD_MODE (0: none).
        px4_main, px4_sub: the PX4 custom mode it is closest to (0, 0: none).
        name: the mode's name in AVAILABLE_MODES (empty for a standard mode, as the
            standard modes service asks).
        selectable: an operator may ask for it (else MAV_MODE_PROPERTY_NOT_USER_SELECTABLE).
        landed_state: MAV_LANDED_STATE; None: from the height (the vehicle flies itself).
    """

    standard_mode: int
    px4_main: int
    px4_sub: int
    name: str
    selectable: bool
    landed_state: int | None


GCS_MODES: dict[SessionState, GcsMode] = {
    S.DISCONNECTED: GcsMode(0, 0, 0, "Disconnected", False, MAV_LANDED_STATE_UNDEFINED),
    S.STANDBY: GcsMode(
        0, PX4_MAIN_AUTO, PX4_AUTO_READY, "Standby", False, MAV_LANDED_STATE_ON_GROUND
    ),
    S.ARMING: GcsMode(
        0, PX4_MAIN_AUTO, PX4_AUTO_READY, "Arming", False, MAV_LANDED_STATE_ON_GROUND
    ),
    S.LANDED: GcsMode(
        0, PX4_MAIN_AUTO, PX4_AUTO_READY, "Landed", False, MAV_LANDED_STATE_ON_GROUND
    ),
    S.TAKEOFF: GcsMode(
        MAV_STANDARD_MODE_TAKEOFF,
        PX4_MAIN_AUTO,
        PX4_AUTO_TAKEOFF,
        "",
        True,
        MAV_LANDED_STATE_TAKEOFF,
    ),
    S.HOLD: GcsMode(
        MAV_STANDARD_MODE_POSITION_HOLD,
        PX4_MAIN_AUTO,
        PX4_AUTO_LOITER,
        "",
        True,
        MAV_LANDED_STATE_IN_AIR,
    ),
    S.MISSION: GcsMode(
        MAV_STANDARD_MODE_MISSION,
        PX4_MAIN_AUTO,
        PX4_AUTO_MISSION,
        "",
        True,
        MAV_LANDED_STATE_IN_AIR,
    ),
    S.REFERENCE: GcsMode(0, PX4_MAIN_OFFBOARD, 0, "Reference", False, MAV_LANDED_STATE_IN_AIR),
    S.LANDING: GcsMode(
        MAV_STANDARD_MODE_LAND, PX4_MAIN_AUTO, PX4_AUTO_LAND, "", True, MAV_LANDED_STATE_LANDING
    ),
    S.HANDOVER: GcsMode(0, 0, 0, "Handover", False, None),
    S.VEHICLE_FAILSAFE: GcsMode(0, 0, 0, "Vehicle failsafe", False, None),
    S.CRASHED: GcsMode(0, 0, 0, "Crashed", False, MAV_LANDED_STATE_ON_GROUND),
}
"""Every session state as ground stations see it (the module docstring)."""

AVAILABLE_MODE_ORDER: tuple[SessionState, ...] = (
    S.HOLD,
    S.MISSION,
    S.LANDING,
    S.TAKEOFF,
    S.STANDBY,
    S.ARMING,
    S.LANDED,
    S.REFERENCE,
    S.HANDOVER,
    S.VEHICLE_FAILSAFE,
    S.CRASHED,
    S.DISCONNECTED,
)
"""AVAILABLE_MODES index 1.. in this order: the four an operator may ask for first."""

STATE_OF_STANDARD_MODE = {
    mode.standard_mode: state for state, mode in GCS_MODES.items() if mode.standard_mode
}
"""The session state each supported standard mode names."""


def heartbeat_custom_mode(state: SessionState) -> int:
    """The daemon's HEARTBEAT custom_mode in ``state`` (the module docstring's layout)."""
    mode = GCS_MODES[state]
    return SESSION_MODE_NUMBERS[state] | px4_custom_mode(mode.px4_main, mode.px4_sub)


def mode_properties(state: SessionState) -> int:
    """AVAILABLE_MODES.properties (MAV_MODE_PROPERTY bits) of ``state``'s mode."""
    return 0 if GCS_MODES[state].selectable else MAV_MODE_PROPERTY_NOT_USER_SELECTABLE


def landed_state(state: SessionState, height_m: float | None) -> int:
    """MAV_LANDED_STATE in ``state``; ``height_m`` (above the take-off point, m, or None)
    decides while the vehicle flies itself (handover, its failsafe)."""
    landed = GCS_MODES[state].landed_state
    if landed is not None:
        return landed
    if height_m is None:
        return MAV_LANDED_STATE_UNDEFINED
    return MAV_LANDED_STATE_IN_AIR if height_m > IN_AIR_ABOVE_M else MAV_LANDED_STATE_ON_GROUND


__all__ = [
    "AVAILABLE_MODE_ORDER",
    "GCS_MODES",
    "MAV_LANDED_STATE_IN_AIR",
    "MAV_LANDED_STATE_LANDING",
    "MAV_LANDED_STATE_ON_GROUND",
    "MAV_LANDED_STATE_TAKEOFF",
    "MAV_LANDED_STATE_UNDEFINED",
    "MAV_MODE_PROPERTY_NOT_USER_SELECTABLE",
    "MAV_STANDARD_MODE_LAND",
    "MAV_STANDARD_MODE_MISSION",
    "MAV_STANDARD_MODE_NON_STANDARD",
    "MAV_STANDARD_MODE_POSITION_HOLD",
    "MAV_STANDARD_MODE_TAKEOFF",
    "PX4_AUTO_LAND",
    "PX4_AUTO_LOITER",
    "PX4_AUTO_MISSION",
    "PX4_AUTO_READY",
    "PX4_AUTO_TAKEOFF",
    "PX4_MAIN_AUTO",
    "PX4_MAIN_OFFBOARD",
    "SESSION_NUMBER_MASK",
    "STATE_OF_STANDARD_MODE",
    "GcsMode",
    "heartbeat_custom_mode",
    "landed_state",
    "mode_properties",
]
