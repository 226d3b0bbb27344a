"""The generic autopilot (``--autopilot generic``, the default): per-motor offboard commands.

What ``offboard-sim`` has always been (README, 'The emulated autopilot'), PX4-like towards an
offboard controller but taking motor speeds:

* HEARTBEAT: MAV_AUTOPILOT_GENERIC, ``custom_mode`` a
  :class:`~offboard.mavlink.generic_autopilot.GenericMode` (with
  MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and GUIDED_ENABLED);
* motor commands (SET_ACTUATOR_CONTROL_TARGET) count only when addressed exactly to the
  vehicle; decoded with :func:`offboard.mavlink.motors.decode_controls`; an invalid one is
  refused and counted, never applied. A valid one keeps the command stream live whatever
  the vehicle does with it; it is applied only while armed in OFFBOARD, and then held
  (zero-order) until the next one. Disarmed: idle (all-zero) commands are counted quietly,
  others refused with a rate-limited STATUSTEXT; in LAND, HOLD and FAILSAFE_LAND they are
  ignored (counted, rate-limited "cmd ignored, <mode>");
* lockstep: a command counts for the current step only when ``time_usec`` equals
  ``time_boot_ms * 1000`` of the state just published; in real time a stamp older than the
  last applied one is stale;
* arming needs the stream live (``arm_stream_s`` without a gap longer than
  ``command_timeout_s``);
* failsafe: armed in OFFBOARD and no valid command for ``command_timeout_s``: FAILSAFE_LAND
  (level and descend, disarm at touchdown), latched until a disarm or an accepted
  DO_SET_MODE OFFBOARD;
* NAV_LAND (LAND; on the ground: disarm at once), NAV_LOITER_UNLIM or DO_SET_MODE HOLD
  (HOLD), DO_SET_MODE OFFBOARD (armed, stream live); every refusal says why.

It has no parameters (an empty table: PARAM_REQUEST_LIST gets nothing).
"""

from __future__ import annotations

import math

import numpy as np

from offboard.core.model import N_INPUTS, FloatArray, hover_trim
from offboard.errors import MessageError
from offboard.mavlink.generic_autopilot import GenericMode, generic_mode_name
from offboard.mavlink.messages import ActuatorTarget, AttitudeTarget, CommandLong
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_GENERIC,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
)
from offboard.mavlink.motors import decode_controls
from sim.autopilots.base import Autopilot, Behaviour, VehicleCore
from sim.autopilots.param_table import ParamTable
from sim.autopilots.stream import CommandStream

ARM_DENIED_TEXT = "Arming denied: no offboard command stream"
"""The STATUSTEXT of an arm request refused for want of a live command stream."""

_BEHAVIOURS = {
    GenericMode.OFFBOARD: Behaviour.OFFBOARD,
    GenericMode.FAILSAFE_LAND: Behaviour.FAILSAFE_DESCEND,
    GenericMode.LAND: Behaviour.LAND,
    GenericMode.HOLD: Behaviour.HOLD,
    GenericMode.CRASHED: Behaviour.IDLE,
}


class GenericAutopilot(Autopilot):
    """The generic personality.

    Args:
        command_timeout_us: failsafe delay and longest gap of a live stream, us.
        arm_stream_us: how long the stream must have run to arm, us.
        motor_channels: controls[] index of motors 1..4.
        command_max_rad_s: per-motor speed that actuator value 1.0 means, rad/s.
    """

    autopilot_type = MAV_AUTOPILOT_GENERIC
    name = "generic"
    initial_mode = GenericMode.OFFBOARD

    def __init__(
        self,
        command_timeout_us: int,
        arm_stream_us: int,
        motor_channels: tuple[int, int, int, int],
        command_max_rad_s: tuple[float, ...],
    ):
        self.command_timeout_us = command_timeout_us
        self.arm_stream_us = arm_stream_us
        self.motor_channels = motor_channels
        self.command_max_rad_s = command_max_rad_s
        self.params = ParamTable((), "cast")
        self.stream = CommandStream(command_timeout_us)
        """The offboard command stream (arming and DO_SET_MODE OFFBOARD need it live)."""
        self.crashed_mode = GenericMode.CRASHED
        self._held_rad_s = np.zeros(N_INPUTS)
        self._last_stamp_us = -1

    # ------------------------------------------------------------------ identity and modes
    def base_mode_flags(self) -> int:
        """CUSTOM_MODE_ENABLED | GUIDED_ENABLED."""
        return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED

    def mode_name(self, mode: int) -> str:
        """``offboard``, ``failsafe_land`` ..."""
        return generic_mode_name(mode)

    def behaviour(self, mode: int) -> Behaviour:
        """OFFBOARD: held motor speeds; the others the stabiliser's (CRASHED: idle)."""
        return _BEHAVIOURS.get(GenericMode(mode), Behaviour.IDLE)

    def mode_after_disarm(self, mode: int) -> int:
        """OFFBOARD: waiting for the next arm."""
        return GenericMode.OFFBOARD

    def failsafe(self, mode: int) -> bool:
        """Whether the command-loss failsafe has the vehicle (FAILSAFE_LAND)."""
        return mode == GenericMode.FAILSAFE_LAND

    def stream_live(self, vehicle: VehicleCore) -> bool:
        """The command stream has run ``arm_stream_s`` without a gap > ``command_timeout_s``."""
        return self.stream.live(vehicle.time_us, self.arm_stream_us)

    # ------------------------------------------------------------------ commands
    def command(self, vehicle: VehicleCore, message: CommandLong) -> int | None:
        """NAV_LAND, NAV_LOITER_UNLIM, DO_SET_MODE (OFFBOARD, HOLD)."""
        command, params = message.command, message.params
        if command == MAV_CMD_NAV_LAND:
            return self._request_land(vehicle)
        if command == MAV_CMD_NAV_LOITER_UNLIM:
            return self._request_hold(vehicle)
        if command == MAV_CMD_DO_SET_MODE:
            return self._request_mode(vehicle, params[0], params[1])
        return None

    def _request_mode(self, vehicle: VehicleCore, base_mode: float, custom_mode: float) -> int:
        """MAV_CMD_DO_SET_MODE: param1 must set the custom-mode bit, param2 the mode."""
        custom = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if not (math.isfinite(base_mode) and base_mode.is_integer() and int(base_mode) & custom):
            return vehicle.deny(f"mode denied: param1 {base_mode:g} not custom")
        if custom_mode == GenericMode.HOLD:
            return self._request_hold(vehicle)
        if custom_mode == GenericMode.OFFBOARD:
            return self._request_offboard(vehicle)
        return vehicle.deny(f"mode {custom_mode:g} denied: offboard or hold only")

    def _request_offboard(self, vehicle: VehicleCore) -> int:
        if not vehicle.armed:
            return vehicle.deny("mode offboard denied: disarmed")
        if not self.stream_live(vehicle):
            return vehicle.deny("mode offboard denied: no command stream")
        if vehicle.mode != GenericMode.OFFBOARD:
            # Until the next command: what the stabiliser gave last (no step in thrust).
            self._held_rad_s = vehicle.applied_rad_s.copy()
            vehicle.change_mode(GenericMode.OFFBOARD, MAV_SEVERITY_INFO, "mode offboard")
        return MAV_RESULT_ACCEPTED

    def _request_hold(self, vehicle: VehicleCore) -> int:
        if not vehicle.armed:
            return vehicle.deny("mode hold denied: disarmed")
        if self.failsafe(vehicle.mode):
            return vehicle.deny("mode hold denied: failsafe latched")
        if vehicle.plant.landed:
            return vehicle.deny("mode hold denied: on the ground")
        if vehicle.mode != GenericMode.HOLD:
            vehicle.take_over(GenericMode.HOLD)
        return MAV_RESULT_ACCEPTED

    def _request_land(self, vehicle: VehicleCore) -> int:
        if not vehicle.armed:
            return vehicle.deny("land denied: disarmed")
        if self.failsafe(vehicle.mode):
            return vehicle.deny("land denied: failsafe latched")
        if vehicle.plant.landed:
            vehicle.disarm("on the ground, disarmed")
        elif vehicle.mode != GenericMode.LAND:
            vehicle.take_over(GenericMode.LAND)
        return MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ arming
    def arm_refusal(self, vehicle: VehicleCore) -> str | None:
        """The command stream must be live."""
        return None if self.stream_live(vehicle) else ARM_DENIED_TEXT

    def armed_now(self, vehicle: VehicleCore, airborne: bool) -> None:
        """Hover speeds in the air (zero on the ground) until the first command; OFFBOARD."""
        self._held_rad_s = hover_trim(vehicle.nominal)[1] if airborne else np.zeros(N_INPUTS)
        if vehicle.mode != GenericMode.OFFBOARD:  # CRASHED: cleared by the arm
            vehicle.change_mode(GenericMode.OFFBOARD, MAV_SEVERITY_INFO, "armed")
        else:
            vehicle.text(MAV_SEVERITY_INFO, "armed")

    def disarmed_now(self, vehicle: VehicleCore) -> None:
        """Motors stop: the held command is zero."""
        self._held_rad_s = np.zeros(N_INPUTS)

    # ------------------------------------------------------------------ setpoints
    def actuator_target(self, vehicle: VehicleCore, message: ActuatorTarget) -> bool:
        """Motor speeds (or actuator values): see the module docstring."""
        c = vehicle.counters
        if message.target != vehicle.identity:
            c.not_addressed += 1
            return False
        if vehicle.lockstep:
            if message.time_usec != vehicle.time_boot_ms * 1000:
                c.stale += 1
                return False
        elif message.time_usec < self._last_stamp_us:
            c.stale += 1
            return False
        try:
            command = decode_controls(
                message.controls,
                message.group_mlx,
                self.motor_channels,
                self.command_max_rad_s,
                message.time_usec,
            )
        except MessageError as err:
            c.refused_invalid += 1
            n = c.refused_invalid
            vehicle.repeated("invalid", MAV_SEVERITY_WARNING, f"cmd refused ({n}): {err}")
            return True
        self.stream.seen(vehicle.time_us)
        if not vehicle.armed:
            if all(w == 0.0 for w in command.omega_rad_s):
                c.idle_disarmed += 1  # the stream an autopilot wants before arming: quiet
            else:
                c.refused_disarmed += 1
                n = c.refused_disarmed
                vehicle.repeated("disarmed", MAV_SEVERITY_NOTICE, f"cmd ignored, disarmed ({n})")
            return True
        if vehicle.mode != GenericMode.OFFBOARD:
            if self.failsafe(vehicle.mode):
                c.refused_failsafe += 1
                n, severity = c.refused_failsafe, MAV_SEVERITY_WARNING
            else:
                c.refused_mode += 1
                n, severity = c.refused_mode, MAV_SEVERITY_NOTICE
            name = generic_mode_name(vehicle.mode)
            vehicle.repeated(f"ignored {name}", severity, f"cmd ignored, {name} ({n})")
            return True
        if c.accepted == 0:
            vehicle.text(MAV_SEVERITY_INFO, "offboard motor commands flowing")
        c.accepted += 1
        self._held_rad_s = np.asarray(command.omega_rad_s, dtype=float)
        self._last_stamp_us = message.time_usec
        return True

    def attitude_target(self, vehicle: VehicleCore, message: AttitudeTarget) -> bool:
        """Not a generic vehicle's input: ignored (it decodes, so it is not a bad frame)."""
        return False

    # ------------------------------------------------------------------ flying
    def before_step(self, vehicle: VehicleCore) -> None:
        """Armed in OFFBOARD with no valid command for ``command_timeout_s``: FAILSAFE_LAND."""
        lost_us = self.stream.age_us(vehicle.time_us)
        if (
            vehicle.armed
            and vehicle.mode == GenericMode.OFFBOARD
            and (lost_us is None or lost_us > self.command_timeout_us)
        ):
            vehicle.counters.failsafes += 1
            since = "ever" if lost_us is None else f"{lost_us / 1e6:.2f} s"
            vehicle.take_over(
                GenericMode.FAILSAFE_LAND,
                MAV_SEVERITY_CRITICAL,
                f"FAILSAFE: no command {since}, landing",
                reset=True,
            )

    def offboard_command(self, vehicle: VehicleCore, xi: FloatArray, dt_s: float) -> FloatArray:
        """The held motor command."""
        return self._held_rad_s

    def touched_down(self, vehicle: VehicleCore, speed_m_s: float) -> None:
        """The failsafe and LAND disarm at touchdown."""
        if self.failsafe(vehicle.mode):
            vehicle.disarm(f"failsafe landed at {speed_m_s:.2f} m/s, disarmed")
        elif vehicle.mode == GenericMode.LAND:
            vehicle.disarm("landed, disarmed")


__all__ = ["ARM_DENIED_TEXT", "GenericAutopilot"]
