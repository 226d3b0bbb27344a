"""The PX4 personality (``--autopilot px4``): OFFBOARD body-rate control, PX4's rules.

* HEARTBEAT: MAV_AUTOPILOT_PX4, ``custom_mode`` = ``main << 16 | sub << 24``
  (:mod:`offboard.mavlink.px4_modes`); boots in POSCTL.
* Setpoints: SET_ATTITUDE_TARGET with type_mask 128 (body rates FRD + thrust) is valid; any
  valid one feeds the setpoint stream in any mode and is held as the latest setpoint; it is
  flown (rates and thrust to the inner loop, held until the next one) only while armed in
  OFFBOARD. Other masks (attitude setpoints) are counted and refused with a rate-limited
  STATUSTEXT: attitude control is not emulated. SET_ACTUATOR_CONTROL_TARGET is ignored
  (counted; one STATUSTEXT, where real PX4 is silent).
* Stream: live when valid setpoints come above 2 Hz (no gap over 0.5 s) and have for at
  least 1 s. DO_SET_MODE OFFBOARD (param2 6) needs it, armed or not; arming needs OFFBOARD
  and the stream live; both refusals say why.
* AUTO.LAND (NAV_LAND or DO_SET_MODE 4/6) and AUTO.LOITER (DO_SET_MODE 4/3 or
  NAV_LOITER_UNLIM), and POSCTL in the air (sticks centred: a position hold), are flown by
  the stabiliser; AUTO.LAND disarms at touchdown (on the ground it disarms at once). Other
  modes are refused ("not emulated"). Disarmed, a mode change is only a change of mode.
* Offboard loss: armed in OFFBOARD and no valid setpoint for COM_OF_LOSS_T: the failsafe
  of COM_OBL_RC_ACT (0 position hold in POSCTL, 4 AUTO.LAND, 5 AUTO.LOITER; the others are
  refused as values), system_status CRITICAL, STATUSTEXT "Failsafe: offboard signal lost
  ..." with the time; it ends with a disarm or an accepted mode change.
* Parameters (integers bytewise): MPC_THR_HOVER (m g / F_max of the nominal airframe),
  COM_OF_LOSS_T, COM_OBL_RC_ACT and the inner loop's gains MC_ROLLRATE_P/I/D, MC_RR_INT_LIM,
  MC_PITCHRATE_P/I/D, MC_PR_INT_LIM, MC_YAWRATE_P/I/D, MC_YR_INT_LIM in the emulator's units
  (:mod:`sim.rate_loop`), not PX4's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from offboard.core.model import FloatArray, VehicleParams
from offboard.mavlink.messages import AttitudeTarget, CommandLong
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_PX4,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
)
from offboard.mavlink.messages.param import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
from offboard.mavlink.messages.setpoint import BODY_RATES_MASK
from offboard.mavlink.px4_modes import (
    LAND_MODE,
    LOITER_MODE,
    OFFBOARD_MODE,
    POSCTL_MODE,
    Px4MainMode,
    px4_custom_mode,
    px4_mode_name,
)
from sim.autopilots.base import Behaviour, VehicleCore
from sim.autopilots.param_table import ParamSpec, ParamTable
from sim.autopilots.rate_base import RateAutopilot, gain_specs
from sim.autopilots.stream import CommandStream
from sim.rate_loop import hover_throttle

STREAM_GAP_US = 500_000
"""A gap longer than this ends the setpoint stream (it must run above 2 Hz), us."""
STREAM_MIN_US = 1_000_000
"""How long the stream must have run for OFFBOARD and arming, us."""
LOSS_ACTIONS = {
    0: POSCTL_MODE,
    4: LAND_MODE,
    5: LOITER_MODE,
}
"""COM_OBL_RC_ACT value -> the failsafe's mode (0 position hold, 4 land, 5 hold)."""
GAIN_NAMES = {
    "roll": ("MC_ROLLRATE_P", "MC_ROLLRATE_I", "MC_ROLLRATE_D", "MC_RR_INT_LIM"),
    "pitch": ("MC_PITCHRATE_P", "MC_PITCHRATE_I", "MC_PITCHRATE_D", "MC_PR_INT_LIM"),
    "yaw": ("MC_YAWRATE_P", "MC_YAWRATE_I", "MC_YAWRATE_D", "MC_YR_INT_LIM"),
}
_BEHAVIOURS = {
    OFFBOARD_MODE: Behaviour.OFFBOARD,
    LAND_MODE: Behaviour.LAND,
    LOITER_MODE: Behaviour.HOLD,
    POSCTL_MODE: Behaviour.HOLD,
}


def px4_specs(nominal: VehicleParams) -> list[ParamSpec]:
    """The PX4 personality's parameter table."""
    return [
        ParamSpec(
            "MPC_THR_HOVER",
            MAV_PARAM_TYPE_REAL32,
            hover_throttle(nominal),
            0.0,
            1.0,
            doc="hover thrust, normalised (m g / F_max of the nominal airframe)",
        ),
        ParamSpec(
            "COM_OF_LOSS_T",
            MAV_PARAM_TYPE_REAL32,
            1.0,
            0.0,
            60.0,
            doc="offboard loss timeout, s",
        ),
        ParamSpec(
            "COM_OBL_RC_ACT",
            MAV_PARAM_TYPE_INT32,
            0,
            0,
            7,
            choices=tuple(float(v) for v in LOSS_ACTIONS),
            doc="offboard loss action: 0 position hold, 4 land, 5 hold (others not emulated)",
        ),
        *gain_specs(GAIN_NAMES),
    ]


class Px4Autopilot(RateAutopilot):
    """The PX4 personality.

    Args:
        nominal: the airframe the autopilot believes in.
        params: initial parameter values (``--param``).

    Raises:
        ConfigError: an unknown parameter or an illegal value.
    """

    autopilot_type = MAV_AUTOPILOT_PX4
    name = "px4"
    initial_mode = POSCTL_MODE

    def __init__(self, nominal: VehicleParams, params: Mapping[str, float] | None = None):
        super().__init__(nominal, GAIN_NAMES)
        self.stream = CommandStream(STREAM_GAP_US)
        """The setpoint stream (valid SET_ATTITUDE_TARGETs, any mode)."""
        self._rates_frd_rad_s = np.zeros(3)
        self._thrust = 0.0
        self._failsafe = False
        self._loss_timeout_us = 1_000_000
        self.params = ParamTable(px4_specs(nominal), "bytewise", params, self.apply_param)

    def apply_param(self, name: str, value: float) -> None:
        """COM_OF_LOSS_T takes effect at once; gains go to the inner loop."""
        if name == "COM_OF_LOSS_T":
            self._loss_timeout_us = round(value * 1e6)
        super().apply_param(name, value)

    # ------------------------------------------------------------------ modes
    def base_mode_flags(self) -> int:
        """CUSTOM_MODE_ENABLED."""
        return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

    def mode_name(self, mode: int) -> str:
        """``offboard``, ``auto.land`` ..."""
        return px4_mode_name(mode)

    def behaviour(self, mode: int) -> Behaviour:
        """OFFBOARD: the inner loop; AUTO.LAND, AUTO.LOITER, POSCTL: the stabiliser."""
        return _BEHAVIOURS.get(mode, Behaviour.HOLD)

    def failsafe(self, mode: int) -> bool:
        """Whether the offboard-loss failsafe has the vehicle."""
        return self._failsafe

    def stream_live(self, vehicle: VehicleCore) -> bool:
        """Setpoints above 2 Hz for at least 1 s."""
        return self.stream.live(vehicle.time_us, STREAM_MIN_US)

    def command(self, vehicle: VehicleCore, message: CommandLong) -> int | None:
        """DO_SET_MODE (OFFBOARD, POSCTL, AUTO.LAND, AUTO.LOITER), NAV_LAND, NAV_LOITER_UNLIM."""
        command, params = message.command, message.params
        if command == MAV_CMD_NAV_LAND:
            return self._request(vehicle, LAND_MODE)
        if command == MAV_CMD_NAV_LOITER_UNLIM:
            return self._request(vehicle, LOITER_MODE)
        if command != MAV_CMD_DO_SET_MODE:
            return None
        base, main, sub = params[0], params[1], params[2]
        custom = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if not (math.isfinite(base) and base.is_integer() and int(base) & custom):
            return vehicle.deny(f"mode denied: param1 {base:g} not custom")
        if not all(math.isfinite(v) and v.is_integer() and 0 <= v <= 255 for v in (main, sub)):
            return vehicle.deny(f"mode denied: bad main/sub mode {main:g}/{sub:g}")
        if int(main) != Px4MainMode.AUTO:
            sub = 0.0
        mode = px4_custom_mode(int(main), int(sub))
        if mode not in _BEHAVIOURS:
            return vehicle.deny(
                f"mode {px4_mode_name(mode)} not emulated (offboard, posctl, auto.loiter,"
                " auto.land)"
            )
        return self._request(vehicle, mode)

    def _request(self, vehicle: VehicleCore, mode: int) -> int:
        if mode == OFFBOARD_MODE and not self.stream_live(vehicle):
            return vehicle.deny("Switching to Offboard denied: no setpoint stream > 2 Hz for 1 s")
        if mode == LOITER_MODE and vehicle.armed and vehicle.plant.landed:
            return vehicle.deny("mode auto.loiter denied: on the ground")
        self._failsafe = False  # the operator (or the daemon) has taken over
        if vehicle.mode == mode:
            return MAV_RESULT_ACCEPTED
        if not vehicle.armed:
            vehicle.change_mode(mode, MAV_SEVERITY_INFO, f"mode {px4_mode_name(mode)}")
        elif mode == LAND_MODE and vehicle.plant.landed:
            vehicle.change_mode(mode, MAV_SEVERITY_INFO, f"mode {px4_mode_name(mode)}")
            vehicle.disarm("landed, disarmed")
        elif mode == OFFBOARD_MODE:
            self.rate_loop.reset()
            vehicle.change_mode(mode, MAV_SEVERITY_INFO, "mode offboard")
        else:
            vehicle.take_over(mode)
        return MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ arming
    def arm_refusal(self, vehicle: VehicleCore) -> str | None:
        """OFFBOARD with the stream live (the emulator arms in nothing else)."""
        if vehicle.mode != OFFBOARD_MODE:
            name = px4_mode_name(vehicle.mode)
            return f"Arming denied: in {name}, the emulated PX4 arms in OFFBOARD only"
        if not self.stream_live(vehicle):
            return "Arming denied: no offboard setpoint stream > 2 Hz for 1 s"
        return None

    def armed_now(self, vehicle: VehicleCore, airborne: bool) -> None:
        """The inner loop starts afresh on the latest setpoint."""
        self.rate_loop.reset()
        vehicle.text(MAV_SEVERITY_INFO, "armed")

    def disarmed_now(self, vehicle: VehicleCore) -> None:
        """A disarm ends the failsafe."""
        self._failsafe = False

    # ------------------------------------------------------------------ setpoints
    def take_setpoint(self, vehicle: VehicleCore, message: AttitudeTarget) -> bool:
        """type_mask 128 only: body rates and thrust."""
        c = vehicle.counters
        if message.type_mask != BODY_RATES_MASK:
            c.refused_invalid += 1
            vehicle.repeated(
                "px4 mask",
                MAV_SEVERITY_WARNING,
                f"SET_ATTITUDE_TARGET type_mask {message.type_mask} refused ({c.refused_invalid}):"
                " attitude control not emulated, body rates only (128)",
            )
            return False
        self.stream.seen(vehicle.time_us)
        self._rates_frd_rad_s = np.asarray(message.body_rates_frd_rad_s, dtype=float)
        self._thrust = float(message.thrust)
        if not vehicle.armed:
            c.idle_disarmed += 1
        elif vehicle.mode != OFFBOARD_MODE:
            c.refused_mode += 1
        else:
            if c.accepted == 0:
                vehicle.text(MAV_SEVERITY_INFO, "offboard setpoints flowing")
            c.accepted += 1
        return True

    # ------------------------------------------------------------------ flying
    def before_step(self, vehicle: VehicleCore) -> None:
        """Armed in OFFBOARD, no valid setpoint for COM_OF_LOSS_T: the COM_OBL_RC_ACT
        failsafe."""
        if not (vehicle.armed and vehicle.mode == OFFBOARD_MODE):
            return
        lost_us = self.stream.age_us(vehicle.time_us)
        if lost_us is not None and lost_us <= self._loss_timeout_us:
            return
        action = int(self.params["COM_OBL_RC_ACT"])
        mode = LOSS_ACTIONS.get(action, LOITER_MODE)
        vehicle.counters.failsafes += 1
        self._failsafe = True
        since = "ever" if lost_us is None else f"{lost_us / 1e6:.2f} s"
        vehicle.take_over(
            mode,
            MAV_SEVERITY_CRITICAL,
            f"Failsafe: offboard signal lost for {since}, {px4_mode_name(mode)}",
            reset=True,
        )

    def offboard_command(self, vehicle: VehicleCore, xi: FloatArray, dt_s: float) -> FloatArray:
        """The latest setpoint through the inner loop."""
        return self.fly_rates(vehicle, xi, self._rates_frd_rad_s, self._thrust, dt_s)

    def touched_down(self, vehicle: VehicleCore, speed_m_s: float) -> None:
        """AUTO.LAND disarms at touchdown."""
        if vehicle.mode == LAND_MODE and vehicle.armed:
            if self._failsafe:
                vehicle.disarm(f"failsafe landed at {speed_m_s:.2f} m/s, disarmed")
            else:
                vehicle.disarm("landed, disarmed")


__all__ = ["GAIN_NAMES", "LOSS_ACTIONS", "Px4Autopilot", "px4_specs"]
