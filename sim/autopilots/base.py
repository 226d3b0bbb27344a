"""The small interface between the emulated vehicle and an autopilot personality.

:class:`sim.vehicle.Vehicle` keeps what every autopilot shares: the plant and sim time,
telemetry, touchdowns and crashes, the stabiliser's own-control behaviours (level and
descend, land, hold), disarming, and STATUSTEXT events. A personality (:class:`Autopilot`:
generic, PX4, ArduPilot Copter) owns what differs between firmwares:

* HEARTBEAT ``autopilot``, its base-mode flags, ``custom_mode`` numbers and names, when it
  reports CRITICAL;
* mode-change requests (MAV_CMD_DO_SET_MODE, NAV_LAND, NAV_LOITER_UNLIM) with their ACKs
  and refusal texts, and the arming rules;
* which setpoint messages it accepts, in which mode and with which type_mask, and what it
  flies with them (held motor speeds, or the inner loop :mod:`sim.rate_loop`);
* its offboard-loss behaviour and timing;
* its parameter table and encoding (:mod:`sim.autopilots.param_table`).

A personality never touches a socket or a clock: it acts through the :class:`VehicleCore`
it is given, on sim time.
"""

from __future__ import annotations

import abc
import enum
from typing import Protocol

from offboard.core.model import FloatArray, VehicleParams
from offboard.mavlink.messages import ActuatorTarget, AttitudeTarget, CommandLong, Peer
from offboard.mavlink.messages.enums import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
from sim.autopilots.param_table import ParamTable
from sim.plant import Plant

INNER_LOOP_STEP_S = 0.0025
"""Physics step (and inner-loop period) of the personalities with a rate loop: 400 Hz, s."""


class Behaviour(enum.Enum):
    """What the vehicle flies in a mode (the personality maps its modes onto these)."""

    OFFBOARD = "offboard"
    """The personality's own command: :meth:`Autopilot.offboard_command`."""
    FAILSAFE_DESCEND = "failsafe descend"
    """The stabiliser levels and descends at ``failsafe_descent_m_s``."""
    LAND = "land"
    """The stabiliser lands on the spot where the mode was entered."""
    HOLD = "hold"
    """The stabiliser holds the point where the mode was entered."""
    IDLE = "idle"
    """Motors stopped (a mode that does not fly, e.g. after a crash)."""


OWN_CONTROL = frozenset({Behaviour.FAILSAFE_DESCEND, Behaviour.LAND, Behaviour.HOLD})
"""Behaviours in which the stabiliser flies the vehicle."""


class Counting(Protocol):
    """The vehicle's counters a personality updates (see :class:`sim.vehicle.Counters`)."""

    accepted: int
    refused_invalid: int
    refused_disarmed: int
    idle_disarmed: int
    refused_failsafe: int
    refused_mode: int
    refused_unsupported: int
    not_addressed: int
    stale: int
    arms_refused: int
    failsafes: int


class VehicleCore(Protocol):
    """What a personality may read and do on the vehicle."""

    @property
    def time_us(self) -> int:
        """Sim time, us."""

    @property
    def time_boot_ms(self) -> int:
        """Sim time in whole ms (what the published state carries)."""

    @property
    def armed(self) -> bool:
        """Whether the motors are armed."""

    @property
    def mode(self) -> int:
        """The current custom_mode."""

    @property
    def identity(self) -> Peer:
        """The vehicle's MAVLink (system, component)."""

    @property
    def lockstep(self) -> bool:
        """Whether the clock is lockstep."""

    @property
    def counters(self) -> Counting:
        """The vehicle's counters."""

    @property
    def plant(self) -> Plant:
        """The true vehicle."""

    @property
    def nominal(self) -> VehicleParams:
        """The airframe the autopilot believes in."""

    @property
    def applied_rad_s(self) -> FloatArray:
        """Rotor speeds commanded over the last physics step, rad/s."""

    def measured_state(self) -> FloatArray:
        """The state as the sensors report it now (model frame)."""

    def text(self, severity: int, text: str) -> None:
        """Send a STATUSTEXT."""

    def repeated(self, kind: str, severity: int, text: str) -> None:
        """A STATUSTEXT for a repeating event, at most once per second of sim time."""

    def deny(self, text: str) -> int:
        """Say why a request is refused; returns MAV_RESULT_DENIED."""

    def change_mode(self, mode: int, severity: int, text: str) -> None:
        """Change custom_mode (counted, said in exactly one STATUSTEXT)."""

    def take_over(
        self,
        mode: int,
        severity: int = ...,
        text: str | None = None,
        *,
        reset: bool | None = None,
    ) -> None:
        """Enter an own-control ``mode`` from the point where the vehicle is now (one text,
        default ``mode <name>``; the stabiliser's memory is reset when coming from offboard,
        or as ``reset`` says)."""

    def disarm(self, reason: str, mode: int | None = None, severity: int = ...) -> None:
        """Stop the motors (one text; ``mode`` afterwards, default unchanged)."""


class Autopilot(abc.ABC):
    """One emulated firmware's behaviour towards an offboard controller.

    Subclasses set :attr:`autopilot_type` and :attr:`initial_mode` and implement the
    abstract methods; the others have the behaviour most firmwares share.
    """

    autopilot_type: int
    """HEARTBEAT.autopilot (MAV_AUTOPILOT_*)."""
    name: str
    """``generic``, ``px4``, ``ardupilot``."""
    initial_mode: int
    """custom_mode at boot."""
    params: ParamTable
    """The parameter table (possibly empty)."""

    def physics_step_s(self, configured_s: float) -> float:
        """The physics step this personality runs, given the configured one, s."""
        return configured_s

    def base_mode_flags(self) -> int:
        """HEARTBEAT.base_mode without the armed flag."""
        return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

    @abc.abstractmethod
    def mode_name(self, mode: int) -> str:
        """A custom_mode's name for texts."""

    @abc.abstractmethod
    def behaviour(self, mode: int) -> Behaviour:
        """What the vehicle flies in ``mode`` (while armed)."""

    crashed_mode: int | None = None
    """custom_mode after a crash (``None``: the mode stays)."""

    def failsafe(self, mode: int) -> bool:
        """Whether the personality's offboard-loss failsafe has the vehicle in ``mode``
        (HEARTBEAT.system_status is then CRITICAL while armed)."""
        return False

    def mode_after_disarm(self, mode: int) -> int:
        """custom_mode after a disarm from ``mode`` (default: unchanged)."""
        return mode

    def stream_live(self, vehicle: VehicleCore) -> bool:
        """Whether the offboard setpoint stream counts as live now (what arming needs)."""
        return False

    @abc.abstractmethod
    def command(self, vehicle: VehicleCore, message: CommandLong) -> int | None:
        """A COMMAND_LONG the personality owns (mode changes): its MAV_RESULT, or ``None``
        when it is not one of its commands."""

    @abc.abstractmethod
    def arm_refusal(self, vehicle: VehicleCore) -> str | None:
        """Why an arm request (while disarmed) is refused now, or ``None`` to arm."""

    @abc.abstractmethod
    def armed_now(self, vehicle: VehicleCore, airborne: bool) -> None:
        """The vehicle has just armed: set the mode and what it flies; say "armed"."""

    def disarmed_now(self, vehicle: VehicleCore) -> None:
        """The vehicle has just disarmed (forget held commands, leave failsafes)."""
        return None

    @abc.abstractmethod
    def actuator_target(self, vehicle: VehicleCore, message: ActuatorTarget) -> bool:
        """SET_ACTUATOR_CONTROL_TARGET; True when it answers the current lockstep state."""

    @abc.abstractmethod
    def attitude_target(self, vehicle: VehicleCore, message: AttitudeTarget) -> bool:
        """SET_ATTITUDE_TARGET; True when it answers the current lockstep state."""

    @abc.abstractmethod
    def before_step(self, vehicle: VehicleCore) -> None:
        """At the start of a physics step: the offboard-loss checks."""

    @abc.abstractmethod
    def offboard_command(self, vehicle: VehicleCore, xi: FloatArray, dt_s: float) -> FloatArray:
        """Rotor speeds (rad/s) for the next ``dt_s`` in :attr:`Behaviour.OFFBOARD`."""

    def took_over(self, vehicle: VehicleCore) -> None:
        """The stabiliser has just taken over (the inner loop may forget its integrators)."""
        return None

    def touched_down(self, vehicle: VehicleCore, speed_m_s: float) -> None:
        """A touchdown that was not a crash (the vehicle already said it): land modes and
        failsafes disarm here."""
        return None


__all__ = [
    "INNER_LOOP_STEP_S",
    "OWN_CONTROL",
    "Autopilot",
    "Behaviour",
    "Counting",
    "VehicleCore",
]
