"""Verdicts on read parameters that several adapters share (pure).

Texts fit a STATUSTEXT (50 characters) and name the parameter, so that an operator knows
what to set.
"""

from __future__ import annotations

from offboard.core.autopilots.base import ParamReadings, ParamSpec, Refusal
from offboard.mavlink.messages.enums import (
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
)

HOVER_THROTTLE_KEY = "autopilot.hover_throttle"


def hover_throttle(readings: ParamReadings, name: str, configured: float | None) -> float | None:
    """The hover throttle: the vehicle's ``name`` when read, else ``configured`` once the
    vehicle has not answered (None: still reading, refused, or unknown)."""
    value = readings.values.get(name)
    if value is not None:
        return value
    if name in readings.unavailable:
        return configured
    return None


def hover_refusal(readings: ParamReadings, name: str, configured: float | None) -> Refusal | None:
    """Why the hover throttle is not known yet (None: it is)."""
    if name in readings.values:
        return None
    if name in readings.refused:
        return MAV_RESULT_DENIED, f"arm refused: {name} {readings.refused[name]:g} out of range"
    if name not in readings.unavailable:
        return MAV_RESULT_TEMPORARILY_REJECTED, f"arm refused: reading {name}"
    if configured is None:
        return MAV_RESULT_DENIED, f"no {name}: set {HOVER_THROTTLE_KEY}"
    return None


def required_refusal(readings: ParamReadings, specs: tuple[ParamSpec, ...]) -> Refusal | None:
    """Why a required parameter is missing (None: every required one has a value)."""
    for spec in specs:
        if not spec.required or spec.name in readings.values:
            continue
        if spec.name in readings.refused:
            value = readings.refused[spec.name]
            return MAV_RESULT_DENIED, f"arm refused: {spec.name} {value:g} out of range"
        if spec.name in readings.unavailable:
            return MAV_RESULT_DENIED, f"arm refused: vehicle has no {spec.name}"
        return MAV_RESULT_TEMPORARILY_REJECTED, f"arm refused: reading {spec.name}"
    return None


__all__ = ["HOVER_THROTTLE_KEY", "hover_refusal", "hover_throttle", "required_refusal"]
