"""PX4's flight modes as HEARTBEAT.custom_mode carries them (pure wire conventions).

``custom_mode`` packs ``main_mode << 16 | sub_mode << 24`` (PX4 ``px4_custom_mode.h``);
MAV_CMD_DO_SET_MODE takes param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = the main
mode, param3 = the sub mode (AUTO only).
"""

from __future__ import annotations

import enum


class Px4MainMode(enum.IntEnum):
    """PX4_CUSTOM_MAIN_MODE."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8
    SIMPLE = 9
    TERMINATION = 10


class Px4AutoMode(enum.IntEnum):
    """PX4_CUSTOM_SUB_MODE_AUTO."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6
    FOLLOW_TARGET = 8
    PRECLAND = 9


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of (main, sub)."""
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


def px4_modes(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of a HEARTBEAT.custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


OFFBOARD_MODE = px4_custom_mode(Px4MainMode.OFFBOARD)
LOITER_MODE = px4_custom_mode(Px4MainMode.AUTO, Px4AutoMode.LOITER)
LAND_MODE = px4_custom_mode(Px4MainMode.AUTO, Px4AutoMode.LAND)
RTL_MODE = px4_custom_mode(Px4MainMode.AUTO, Px4AutoMode.RTL)
POSCTL_MODE = px4_custom_mode(Px4MainMode.POSCTL)


def px4_mode_name(custom_mode: int) -> str:
    """``offboard``, ``auto.loiter``, ``posctl`` ... (``mode <main>.<sub>`` if unknown)."""
    main, sub = px4_modes(custom_mode)
    try:
        main_name = Px4MainMode(main).name.lower()
    except ValueError:
        return f"mode {main}.{sub}"
    if main != Px4MainMode.AUTO:
        return main_name
    try:
        return f"auto.{Px4AutoMode(sub).name.lower()}"
    except ValueError:
        return f"auto.{sub}"


__all__ = [
    "LAND_MODE",
    "LOITER_MODE",
    "OFFBOARD_MODE",
    "POSCTL_MODE",
    "RTL_MODE",
    "Px4AutoMode",
    "Px4MainMode",
    "px4_custom_mode",
    "px4_mode_name",
    "px4_modes",
]
