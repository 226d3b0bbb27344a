"""Output encoders: the controller's rotor speeds as what the vehicle takes, one per mode.

:func:`make_encoder` builds the one for an output mode (:data:`~offboard.core.autopilots.base.
OutputMode`); :mod:`.motors` is today's per-motor convention, :mod:`.attitude_rate` the body
rates and thrust of PX4 and ArduPilot.
"""

from __future__ import annotations

from collections.abc import Sequence

from offboard.core.autopilots.base import OutputMode
from offboard.core.model import VehicleParams, hover_trim
from offboard.core.output.attitude_rate import AttitudeRateEncoder
from offboard.core.output.base import MotorControls, OutputEncoder, RateSetpoint, Setpoint
from offboard.core.output.motors import MotorEncoder


def make_encoder(
    mode: OutputMode,
    params: VehicleParams,
    period_s: float,
    hover_altitude_m: float,
    channels: Sequence[int],
    hover_throttle: float | None = None,
) -> OutputEncoder:
    """The encoder of ``mode`` for the vehicle ``params`` (``hover_throttle``: attitude
    rate only, None while unknown)."""
    if mode == "attitude_rate":
        return AttitudeRateEncoder(params, period_s, hover_altitude_m, hover_throttle)
    hover = hover_trim(params, hover_altitude_m)[1]
    return MotorEncoder(mode, channels, params.motor_max_rad_s, hover.tolist())


__all__ = [
    "AttitudeRateEncoder",
    "MotorControls",
    "MotorEncoder",
    "OutputEncoder",
    "RateSetpoint",
    "Setpoint",
    "make_encoder",
]
