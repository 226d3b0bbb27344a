"""The emulated autopilots' personalities: ``generic``, ``px4``, ``ardupilot``.

:func:`make_autopilot` builds one by name; :func:`physics_step_for` is the physics step it
runs (the personalities with an inner rate loop run it at 400 Hz at least).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from offboard.core.model import VehicleParams
from offboard.errors import ConfigError
from sim.autopilots.ardupilot import ArduPilotCopter
from sim.autopilots.base import INNER_LOOP_STEP_S, Autopilot
from sim.autopilots.generic import GenericAutopilot
from sim.autopilots.px4 import Px4Autopilot
from sim.config import EmulatorConfig

if TYPE_CHECKING:
    from sim.vehicle import VehicleSettings

AUTOPILOTS = ("generic", "px4", "ardupilot")
"""The personalities ``--autopilot`` takes."""


def physics_step_for(emu: EmulatorConfig) -> float:
    """The physics step of ``emu``'s personality: ``physics_step_s`` for the generic one, at
    most :data:`~sim.autopilots.base.INNER_LOOP_STEP_S` (2.5 ms) for px4 and ardupilot, s."""
    if emu.autopilot == "generic":
        return emu.physics_step_s
    return min(emu.physics_step_s, INNER_LOOP_STEP_S)


def make_autopilot(
    name: str,
    settings: VehicleSettings,
    nominal: VehicleParams,
    params: Mapping[str, float] | None = None,
) -> Autopilot:
    """The personality called ``name`` for a vehicle with ``settings`` and the ``nominal``
    airframe, its parameters starting at ``params`` (else their defaults).

    Raises:
        ConfigError: an unknown personality, or a parameter it does not have or a value it
            refuses (naming it).
    """
    if name == "generic":
        if params:
            raise ConfigError(f"the generic autopilot has no parameters: {sorted(params)}")
        return GenericAutopilot(
            settings.command_timeout_us,
            settings.arm_stream_us,
            settings.motor_channels,
            settings.command_max_rad_s,
        )
    if name == "px4":
        return Px4Autopilot(nominal, params)
    if name == "ardupilot":
        return ArduPilotCopter(nominal, params)
    raise ConfigError(f"unknown autopilot {name!r} (expected one of {', '.join(AUTOPILOTS)})")


__all__ = ["AUTOPILOTS", "make_autopilot", "physics_step_for"]
