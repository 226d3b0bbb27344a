"""What PX4 and ArduPilot personalities share: SET_ATTITUDE_TARGET in, the inner loop out.

* A setpoint counts only when addressed exactly to the vehicle; in lockstep its
  ``time_boot_ms`` must equal the published state's (other stamps are stale, ignored, and
  do not advance the step), in real time a stamp older than the last one taken is stale.
* What a setpoint means (which mode, which type_mask, thrust as throttle or climb rate) is
  the personality's (:meth:`RateAutopilot.take_setpoint`).
* Per-motor commands (SET_ACTUATOR_CONTROL_TARGET) are ignored and counted; the first one
  gets a STATUSTEXT (an emulator's courtesy: the real firmwares are silent).
* The inner loop (:class:`sim.rate_loop.RateLoop`) runs once per physics step (at most
  2.5 ms), its gains are parameters (:data:`GAIN_FIELDS`), and it forgets its integrators
  while the vehicle rests on the ground and whenever the stabiliser has flown.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping

from offboard.core.model import FloatArray, VehicleParams
from offboard.mavlink.messages import ActuatorTarget, AttitudeTarget
from offboard.mavlink.messages.enums import MAV_SEVERITY_NOTICE
from offboard.mavlink.messages.param import MAV_PARAM_TYPE_REAL32
from sim.autopilots.base import INNER_LOOP_STEP_S, Autopilot, VehicleCore
from sim.autopilots.param_table import ParamSpec
from sim.rate_loop import RateGains, RateLoop

GAIN_FIELDS = ("p_per_s", "i_per_s2", "d", "i_limit_rad_s2")
"""The :class:`sim.rate_loop.AxisGains` fields, in the order of a personality's gain names."""
_GAIN_DOCS = (
    "rate P, (rad/s^2)/(rad/s)",
    "rate I, (rad/s^2)/rad",
    "rate D (on the measurement), (rad/s^2)/(rad/s^2)",
    "integrator limit, rad/s^2",
)
_GAIN_HI = (1000.0, 10_000.0, 10.0, 1000.0)


def gain_specs(names: Mapping[str, tuple[str, str, str, str]]) -> list[ParamSpec]:
    """REAL32 parameters for the rate gains: ``names[axis]`` = (P, I, D, IMAX) names."""
    defaults = RateGains()
    out = []
    for axis, axis_names in names.items():
        gains = getattr(defaults, axis)
        for name, fieldname, doc, hi in zip(
            axis_names, GAIN_FIELDS, _GAIN_DOCS, _GAIN_HI, strict=True
        ):
            out.append(
                ParamSpec(
                    name,
                    MAV_PARAM_TYPE_REAL32,
                    float(getattr(gains, fieldname)),
                    0.0,
                    hi,
                    doc=f"{axis} {doc} (the emulator's units)",
                )
            )
    return out


class RateAutopilot(Autopilot):
    """A personality flying SET_ATTITUDE_TARGET body rates through the inner loop.

    Args:
        nominal: the airframe the autopilot believes in.
        gain_names: per axis (roll, pitch, yaw) the parameter names of P, I, D, IMAX.
    """

    def __init__(self, nominal: VehicleParams, gain_names: Mapping[str, tuple[str, str, str, str]]):
        self.nominal = nominal
        self.rate_loop = RateLoop(nominal)
        self._gain_of = {
            name: (axis, fieldname)
            for axis, names in gain_names.items()
            for name, fieldname in zip(names, GAIN_FIELDS, strict=True)
        }
        self._last_stamp_ms = -1
        self._told_unsupported = False

    def physics_step_s(self, configured_s: float) -> float:
        """At most 2.5 ms: the inner loop runs once per physics step."""
        return min(configured_s, INNER_LOOP_STEP_S)

    def apply_param(self, name: str, value: float) -> None:
        """A parameter changed: rate gains go to the inner loop (override for the rest)."""
        where = self._gain_of.get(name)
        if where is not None:
            self.rate_loop.gains = self.rate_loop.gains.with_gain(where[0], where[1], value)

    # ------------------------------------------------------------------ setpoints
    def actuator_target(self, vehicle: VehicleCore, message: ActuatorTarget) -> bool:
        """Ignored and counted (one STATUSTEXT; the real firmware is silent)."""
        vehicle.counters.refused_unsupported += 1
        if not self._told_unsupported:
            self._told_unsupported = True
            vehicle.text(
                MAV_SEVERITY_NOTICE,
                f"SET_ACTUATOR_CONTROL_TARGET unsupported by {self.name} (ignored)",
            )
        return False

    def attitude_target(self, vehicle: VehicleCore, message: AttitudeTarget) -> bool:
        """Addressing and stamp checks, then :meth:`take_setpoint`."""
        c = vehicle.counters
        if message.target != vehicle.identity:
            c.not_addressed += 1
            return False
        if vehicle.lockstep:
            if message.time_boot_ms != vehicle.time_boot_ms:
                c.stale += 1
                return False
        elif message.time_boot_ms < self._last_stamp_ms:
            c.stale += 1
            return False
        if self.take_setpoint(vehicle, message):
            self._last_stamp_ms = message.time_boot_ms
        return True

    @abc.abstractmethod
    def take_setpoint(self, vehicle: VehicleCore, message: AttitudeTarget) -> bool:
        """A setpoint addressed to the vehicle with a current stamp: True if it is valid."""

    # ------------------------------------------------------------------ flying
    def fly_rates(
        self,
        vehicle: VehicleCore,
        xi: FloatArray,
        rates_frd_rad_s: FloatArray,
        thrust: float,
        dt_s: float,
    ) -> FloatArray:
        """The inner loop's rotor speeds (its integrators forgotten while on the ground)."""
        if vehicle.plant.landed:
            self.rate_loop.reset()
        return self.rate_loop.step(xi, rates_frd_rad_s, thrust, dt_s)

    def took_over(self, vehicle: VehicleCore) -> None:
        """The stabiliser flies: the inner loop starts afresh when offboard resumes."""
        self.rate_loop.reset()


__all__ = ["GAIN_FIELDS", "RateAutopilot", "gain_specs"]
