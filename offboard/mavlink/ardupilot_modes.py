"""ArduPilot Copter's flight modes as HEARTBEAT.custom_mode carries them (pure).

``custom_mode`` is the mode number; MAV_CMD_DO_SET_MODE takes param1 =
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and param2 = the number.
"""

from __future__ import annotations

import enum


class CopterMode(enum.IntEnum):
    """ArduCopter ``Mode::Number``."""

    STABILIZE = 0
    ACRO = 1
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    CIRCLE = 7
    LAND = 9
    DRIFT = 11
    SPORT = 13
    FLIP = 14
    AUTOTUNE = 15
    POSHOLD = 16
    BRAKE = 17
    THROW = 18
    AVOID_ADSB = 19
    GUIDED_NOGPS = 20
    SMART_RTL = 21


OFFBOARD_MODES = frozenset({CopterMode.GUIDED, CopterMode.GUIDED_NOGPS})
"""Modes that take SET_ATTITUDE_TARGET."""


def copter_mode_name(custom_mode: int) -> str:
    """``guided_nogps``, ``land`` ... (``mode <n>`` if unknown)."""
    try:
        return CopterMode(custom_mode).name.lower()
    except ValueError:
        return f"mode {custom_mode}"


__all__ = ["OFFBOARD_MODES", "CopterMode", "copter_mode_name"]
