"""The generic autopilot's custom modes: what ``offboard-sim`` puts in HEARTBEAT.custom_mode.

The emulator presents as MAV_AUTOPILOT_GENERIC and reports what its autopilot is doing in
``custom_mode`` (with ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`` set), the way PX4 and ArduPilot
report theirs. The daemon's view of the vehicle reads these values; the emulator writes them.
A vehicle accepts ``MAV_CMD_DO_SET_MODE`` (param1 = 1, param2 = the mode) for
:attr:`GenericMode.OFFBOARD` and :attr:`GenericMode.HOLD`, ``MAV_CMD_NAV_LAND`` for
:attr:`GenericMode.LAND` and ``MAV_CMD_NAV_LOITER_UNLIM`` for :attr:`GenericMode.HOLD`.
"""

from __future__ import annotations

import enum


class GenericMode(enum.IntEnum):
    """HEARTBEAT.custom_mode of the generic (emulated) autopilot."""

    OFFBOARD = 1
    """Following offboard motor commands (or waiting for them)."""
    FAILSAFE_LAND = 2
    """The command-loss failsafe: levelling and descending by itself; latched until disarm."""
    LAND = 3
    """Landing by itself on request (MAV_CMD_NAV_LAND); disarms at touchdown."""
    HOLD = 4
    """Holding its position by itself on request (NAV_LOITER_UNLIM or DO_SET_MODE)."""
    CRASHED = 5
    """It hit the ground too fast (or tipped over): disarmed."""


FAILSAFE_MODES = frozenset({GenericMode.FAILSAFE_LAND})
"""Modes that are the vehicle's own failsafe (not something the daemon asked for)."""
OWN_CONTROL_MODES = frozenset({GenericMode.FAILSAFE_LAND, GenericMode.LAND, GenericMode.HOLD})
"""Modes in which the vehicle flies itself and ignores offboard motor commands."""


def generic_mode_name(custom_mode: int) -> str:
    """The name of a custom mode (``mode <n>`` if unknown)."""
    try:
        return GenericMode(custom_mode).name.lower()
    except ValueError:
        return f"mode {custom_mode}"


__all__ = ["FAILSAFE_MODES", "OWN_CONTROL_MODES", "GenericMode", "generic_mode_name"]
