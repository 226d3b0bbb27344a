"""The ArduPilot Copter personality (``--autopilot ardupilot``): GUIDED_NOGPS body rates.

* HEARTBEAT: MAV_AUTOPILOT_ARDUPILOTMEGA, ``custom_mode`` the Copter mode number
  (:mod:`offboard.mavlink.ardupilot_modes`); boots in STABILIZE.
* DO_SET_MODE (param2): GUIDED_NOGPS (20), GUIDED (4), LAND (9), LOITER (5), STABILIZE (0,
  only while disarmed: there is no RC to fly it); NAV_LAND is LAND. LAND and LOITER are
  flown by the stabiliser; LAND disarms at touchdown. Others are refused ("not emulated").
* Arming: in GUIDED or GUIDED_NOGPS (no stream needed); refused elsewhere, saying why
  (STABILIZE needs RC, which the emulator has not).
* Setpoints: SET_ATTITUDE_TARGET only in GUIDED / GUIDED_NOGPS, with all three rates
  (type_mask & 7 == 0) and the attitude ignored (128; a quaternion setpoint is refused:
  attitude control is not emulated) and the thrust present. Refusals are counted, with a
  rate-limited STATUSTEXT (emulator-only: ArduPilot ignores them silently).
* Thrust: a throttle when GUID_OPTIONS has bit 3 (8), else a climb-rate demand: 0.5 holds
  the altitude, 0 is -WPNAV_SPEED_DN, 1 is +PILOT_SPEED_UP (cm/s, ArduPilot's units),
  linear in between, flown by a vertical-speed PI loop (:class:`ClimbLoop`) around the
  hover throttle MOT_THST_HOVER.
* ATC_ANGLE_BOOST = 1: the throttle is divided by cos(roll) cos(pitch), the boost capped at
  2 (tilt 60 deg) and faded out towards inverted flight (factor min(1, 10 cos_tilt)): the
  classic multicopter angle boost (:func:`boosted_throttle`).
* GUID_TIMEOUT without a setpoint (armed in GUIDED*): it levels the attitude (rates from a
  proportional angle loop, ATC_ANG_RLL_P / ATC_ANG_PIT_P in 1/s) with zero climb rate, stays
  in the mode and says "guided timeout: levelling (3.00 s)" (the time since the last
  setpoint; an emulator-only STATUSTEXT: the real firmware is silent). The same until the
  first setpoint after arming or entering GUIDED.
* Parameters (integers cast): MOT_THST_HOVER, GUID_OPTIONS 0, ATC_ANGLE_BOOST 1,
  GUID_TIMEOUT 3.0 (ArduPilot's defaults), MOT_THST_EXPO 0.65 (informational: the
  emulated thrust is already linear in the throttle), WPNAV_SPEED_DN, PILOT_SPEED_UP, the
  levelling gains and the inner loop's ATC_RAT_RLL_P/I/D/IMAX, ATC_RAT_PIT_*,
  ATC_RAT_YAW_* in the emulator's units (:mod:`sim.rate_loop`), not ArduPilot's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from offboard.core.model import PHI, THETA, ZD, FloatArray, VehicleParams
from offboard.mavlink.ardupilot_modes import OFFBOARD_MODES, CopterMode, copter_mode_name
from offboard.mavlink.messages import AttitudeTarget, CommandLong
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
)
from offboard.mavlink.messages.param import (
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
)
from offboard.mavlink.messages.setpoint import IGNORE_ATTITUDE, IGNORE_THRUST
from sim.autopilots.base import Behaviour, VehicleCore
from sim.autopilots.param_table import ParamSpec, ParamTable
from sim.autopilots.rate_base import RateAutopilot, gain_specs
from sim.rate_loop import hover_throttle

GUID_OPTIONS_THRUST = 8
"""GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET.thrust is a throttle, not a climb rate."""
RATES_MASK = 7
"""type_mask bits of the three body rates (all must be clear)."""
MAX_BOOST = 2.0
"""Largest angle boost: 1 / cos(60 deg)."""
GAIN_NAMES = {
    "roll": ("ATC_RAT_RLL_P", "ATC_RAT_RLL_I", "ATC_RAT_RLL_D", "ATC_RAT_RLL_IMAX"),
    "pitch": ("ATC_RAT_PIT_P", "ATC_RAT_PIT_I", "ATC_RAT_PIT_D", "ATC_RAT_PIT_IMAX"),
    "yaw": ("ATC_RAT_YAW_P", "ATC_RAT_YAW_I", "ATC_RAT_YAW_D", "ATC_RAT_YAW_IMAX"),
}
_BEHAVIOURS = {
    CopterMode.GUIDED: Behaviour.OFFBOARD,
    CopterMode.GUIDED_NOGPS: Behaviour.OFFBOARD,
    CopterMode.LAND: Behaviour.LAND,
    CopterMode.LOITER: Behaviour.HOLD,
    CopterMode.STABILIZE: Behaviour.IDLE,
}


def boosted_throttle(throttle: float, phi_rad: float, theta_rad: float) -> float:
    """Angle boost: ``throttle / (cos(roll) cos(pitch))``, the boost at most 2 (60 deg),
    faded to nothing towards inverted (``min(1, 10 cos_tilt)``); result within 0..1."""
    cos_tilt = math.cos(phi_rad) * math.cos(theta_rad)
    fade = min(max(10.0 * cos_tilt, 0.0), 1.0)
    boost = 1.0 / min(max(cos_tilt, 1.0 / MAX_BOOST), 1.0)
    return min(max(throttle * fade * boost, 0.0), 1.0)


def climb_demand_m_s(thrust: float, down_m_s: float, up_m_s: float) -> float:
    """The climb rate (m/s, > 0 up) a thrust field means without GUID_OPTIONS bit 3: 0.5
    holds, 0 descends at ``down_m_s``, 1 climbs at ``up_m_s``, linear in between."""
    if thrust >= 0.5:
        return (thrust - 0.5) * 2.0 * up_m_s
    return (thrust - 0.5) * 2.0 * down_m_s


@dataclass
class ClimbLoop:
    """A vertical-speed PI loop: climb-rate demand to throttle around the hover throttle.

    Attributes:
        p_per_s: acceleration demand per m/s of climb-rate error, 1/s.
        i_per_s2: per m of integrated error, 1/s^2.
        i_limit_m_s2: largest integral contribution, m/s^2.
        integral_m: the integrated climb-rate error, m.
    """

    p_per_s: float = 3.0
    i_per_s2: float = 2.0
    i_limit_m_s2: float = 3.0
    integral_m: float = 0.0

    def reset(self) -> None:
        """Forget the integral."""
        self.integral_m = 0.0

    def throttle(
        self, demand_m_s: float, climb_m_s: float, hover: float, gravity_m_s2: float, dt_s: float
    ) -> float:
        """Throttle (0..1) for a climb-rate demand, the measured climb rate (m/s) and the
        hover throttle."""
        error = demand_m_s - climb_m_s
        limit = self.i_limit_m_s2 / self.i_per_s2
        self.integral_m = min(max(self.integral_m + error * dt_s, -limit), limit)
        accel = self.p_per_s * error + self.i_per_s2 * self.integral_m
        return min(max(hover * (1.0 + accel / gravity_m_s2), 0.0), 1.0)


def ardupilot_specs(nominal: VehicleParams) -> list[ParamSpec]:
    """The ArduPilot personality's parameter table."""
    real = MAV_PARAM_TYPE_REAL32
    return [
        ParamSpec("MOT_THST_HOVER", real, hover_throttle(nominal), 0.0, 1.0, doc="hover throttle"),
        ParamSpec("GUID_OPTIONS", MAV_PARAM_TYPE_INT32, 0, 0, 2**16 - 1, doc="bit 3 (8): thrust"),
        ParamSpec("ATC_ANGLE_BOOST", MAV_PARAM_TYPE_INT8, 1, 0, 1, doc="angle boost on/off"),
        ParamSpec("GUID_TIMEOUT", real, 3.0, 0.1, 5.0, doc="setpoint timeout in guided, s"),
        ParamSpec("MOT_THST_EXPO", real, 0.65, -1.0, 1.0, doc="informational (thrust linear)"),
        ParamSpec("WPNAV_SPEED_DN", real, 150.0, 10.0, 500.0, doc="thrust 0 descent, cm/s"),
        ParamSpec("PILOT_SPEED_UP", real, 250.0, 10.0, 500.0, doc="thrust 1 climb, cm/s"),
        ParamSpec("ATC_ANG_RLL_P", real, 6.0, 0.0, 30.0, doc="levelling roll, (rad/s)/rad"),
        ParamSpec("ATC_ANG_PIT_P", real, 6.0, 0.0, 30.0, doc="levelling pitch, (rad/s)/rad"),
        *gain_specs(GAIN_NAMES),
    ]


class ArduPilotCopter(RateAutopilot):
    """The ArduPilot Copter personality.

    Args:
        nominal: the airframe the autopilot believes in.
        params: initial parameter values (``--param``).

    Raises:
        ConfigError: an unknown parameter or an illegal value.
    """

    autopilot_type = MAV_AUTOPILOT_ARDUPILOTMEGA
    name = "ardupilot"
    initial_mode = CopterMode.STABILIZE

    def __init__(self, nominal: VehicleParams, params: Mapping[str, float] | None = None):
        super().__init__(nominal, GAIN_NAMES)
        self.climb = ClimbLoop()
        self._setpoint: tuple[FloatArray, float] | None = None
        self._last_setpoint_us = 0
        self._timed_out = False
        self.params = ParamTable(ardupilot_specs(nominal), "cast", params, self.apply_param)
        self.last_throttle = 0.0
        """The throttle given to the inner loop in the latest step (after the boost), 0..1."""

    # ------------------------------------------------------------------ modes
    def base_mode_flags(self) -> int:
        """CUSTOM_MODE_ENABLED."""
        return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

    def mode_name(self, mode: int) -> str:
        """``guided_nogps``, ``land`` ..."""
        return copter_mode_name(mode)

    def behaviour(self, mode: int) -> Behaviour:
        """GUIDED*: setpoints through the inner loop; LAND, LOITER: the stabiliser."""
        return _BEHAVIOURS.get(CopterMode(mode), Behaviour.IDLE)

    def command(self, vehicle: VehicleCore, message: CommandLong) -> int | None:
        """DO_SET_MODE and NAV_LAND."""
        if message.command == MAV_CMD_NAV_LAND:
            return self._request(vehicle, CopterMode.LAND)
        if message.command != MAV_CMD_DO_SET_MODE:
            return None
        base, number = message.params[0], message.params[1]
        custom = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if not (math.isfinite(base) and base.is_integer() and int(base) & custom):
            return vehicle.deny(f"mode denied: param1 {base:g} not custom")
        if not (math.isfinite(number) and number.is_integer()) or int(number) not in set(
            _BEHAVIOURS
        ):
            return vehicle.deny(
                f"mode {number:g} not emulated (GUIDED_NOGPS 20, GUIDED 4, LAND 9, LOITER 5)"
            )
        return self._request(vehicle, CopterMode(int(number)))

    def _request(self, vehicle: VehicleCore, mode: CopterMode) -> int:
        name = copter_mode_name(mode)
        if vehicle.mode == mode:
            return MAV_RESULT_ACCEPTED
        if not vehicle.armed:
            vehicle.change_mode(mode, MAV_SEVERITY_INFO, f"mode {name}")
            return MAV_RESULT_ACCEPTED
        if mode == CopterMode.STABILIZE:
            return vehicle.deny("mode stabilize denied: no RC to fly it")
        if mode == CopterMode.LOITER and vehicle.plant.landed:
            return vehicle.deny("mode loiter denied: on the ground")
        if mode in OFFBOARD_MODES:
            self._enter_guided(vehicle)
            vehicle.change_mode(mode, MAV_SEVERITY_INFO, f"mode {name}")
        elif mode == CopterMode.LAND and vehicle.plant.landed:
            vehicle.change_mode(mode, MAV_SEVERITY_INFO, f"mode {name}")
            vehicle.disarm("landed, disarmed")
        else:
            vehicle.take_over(mode)
        return MAV_RESULT_ACCEPTED

    def _enter_guided(self, vehicle: VehicleCore) -> None:
        """Guided starts level with zero climb until its first setpoint."""
        self._setpoint = None
        self._last_setpoint_us = vehicle.time_us
        self._timed_out = False
        self.rate_loop.reset()
        self.climb.reset()

    # ------------------------------------------------------------------ arming
    def arm_refusal(self, vehicle: VehicleCore) -> str | None:
        """GUIDED or GUIDED_NOGPS only."""
        if vehicle.mode in OFFBOARD_MODES:
            return None
        name = copter_mode_name(vehicle.mode)
        if vehicle.mode == CopterMode.STABILIZE:
            return "PreArm: RC not found (STABILIZE needs RC); arm in GUIDED or GUIDED_NOGPS"
        return f"Arm: mode {name} not armable here; arm in GUIDED or GUIDED_NOGPS"

    def armed_now(self, vehicle: VehicleCore, airborne: bool) -> None:
        """Level with zero climb until the first setpoint."""
        self._enter_guided(vehicle)
        vehicle.text(MAV_SEVERITY_INFO, "armed")

    # ------------------------------------------------------------------ setpoints
    def take_setpoint(self, vehicle: VehicleCore, message: AttitudeTarget) -> bool:
        """In GUIDED*, all three rates, attitude ignored, thrust present."""
        c, mask = vehicle.counters, message.type_mask
        if vehicle.mode not in OFFBOARD_MODES:
            c.refused_mode += 1
            vehicle.repeated(
                "ap mode",
                MAV_SEVERITY_NOTICE,
                f"SET_ATTITUDE_TARGET ignored in {copter_mode_name(vehicle.mode)}"
                f" ({c.refused_mode}): GUIDED or GUIDED_NOGPS only",
            )
            return False
        problem = None
        if mask & RATES_MASK:
            problem = "a body rate is missing (type_mask & 7 must be 0)"
        elif not mask & IGNORE_ATTITUDE:
            problem = "attitude control not emulated (set type_mask 128)"
        elif mask & IGNORE_THRUST:
            problem = "the thrust is missing"
        if problem is not None:
            c.refused_invalid += 1
            vehicle.repeated(
                "ap mask",
                MAV_SEVERITY_WARNING,
                f"SET_ATTITUDE_TARGET type_mask {mask} refused ({c.refused_invalid}): {problem}",
            )
            return False
        self._setpoint = (np.asarray(message.body_rates_frd_rad_s, dtype=float), message.thrust)
        self._last_setpoint_us = vehicle.time_us
        if self._timed_out:
            self._timed_out = False
            vehicle.text(MAV_SEVERITY_INFO, "guided setpoints resumed")
        if vehicle.armed:
            c.accepted += 1
        else:
            c.idle_disarmed += 1
        return True

    # ------------------------------------------------------------------ flying
    def before_step(self, vehicle: VehicleCore) -> None:
        """GUID_TIMEOUT without a setpoint: level, zero climb (once, with a text)."""
        if self._timed_out or not vehicle.armed or vehicle.mode not in OFFBOARD_MODES:
            return
        lost_us = vehicle.time_us - self._last_setpoint_us
        if lost_us > round(self.params["GUID_TIMEOUT"] * 1e6):
            self._timed_out = True
            self._setpoint = None
            vehicle.text(MAV_SEVERITY_WARNING, f"guided timeout: levelling ({lost_us / 1e6:.2f} s)")

    @property
    def timed_out(self) -> bool:
        """Whether GUID_TIMEOUT has passed since the latest setpoint."""
        return self._timed_out

    def offboard_command(self, vehicle: VehicleCore, xi: FloatArray, dt_s: float) -> FloatArray:
        """Setpoint (or levelling) rates; throttle or climb rate; angle boost; inner loop."""
        p, nominal = self.params, self.nominal
        hover, g = p["MOT_THST_HOVER"], nominal.gravity_m_s2
        if self._setpoint is None:
            rates = np.array(
                [-p["ATC_ANG_RLL_P"] * float(xi[PHI]), p["ATC_ANG_PIT_P"] * float(xi[THETA]), 0.0]
            )
            demand_m_s: float | None = 0.0
            thrust = 0.5
        else:
            rates, thrust = self._setpoint
            demand_m_s = None
            if not int(p["GUID_OPTIONS"]) & GUID_OPTIONS_THRUST:
                demand_m_s = climb_demand_m_s(
                    thrust, p["WPNAV_SPEED_DN"] / 100.0, p["PILOT_SPEED_UP"] / 100.0
                )
        if demand_m_s is None:
            throttle = thrust
        elif vehicle.plant.landed and demand_m_s <= 0.0:
            self.climb.reset()
            throttle = 0.0  # on the ground, not asked to climb: spooled down
        else:
            throttle = self.climb.throttle(demand_m_s, float(xi[ZD]), hover, g, dt_s)
        if int(p["ATC_ANGLE_BOOST"]):
            throttle = boosted_throttle(throttle, float(xi[PHI]), float(xi[THETA]))
        self.last_throttle = throttle
        return self.fly_rates(vehicle, xi, rates, throttle, dt_s)

    def touched_down(self, vehicle: VehicleCore, speed_m_s: float) -> None:
        """LAND disarms at touchdown."""
        if vehicle.mode == CopterMode.LAND and vehicle.armed:
            vehicle.disarm("landed, disarmed")

    def took_over(self, vehicle: VehicleCore) -> None:
        """The stabiliser flies: both loops start afresh later."""
        super().took_over(vehicle)
        self.climb.reset()


__all__ = [
    "GUID_OPTIONS_THRUST",
    "ArduPilotCopter",
    "ClimbLoop",
    "ardupilot_specs",
    "boosted_throttle",
    "climb_demand_m_s",
]
