"""The emulated vehicle and its autopilot: pure logic driven by sim time and decoded inputs.

:class:`Vehicle` owns the plant and everything a flight controller would decide: arming,
validation of motor commands, its flight modes (offboard, the command-loss failsafe, land,
hold, crashed), telemetry scheduling and the events reported as STATUSTEXT. It never touches
a socket or a clock: the shell (:mod:`sim.emulator`) feeds it :data:`Inbound` values (decoded
by :mod:`offboard.mavlink.codec`), tells it when to advance simulated time, and sends what
:meth:`Vehicle.drain` returns.

It behaves like PX4 towards an offboard controller (README, 'The emulated autopilot'):

* HEARTBEAT: MAV_AUTOPILOT_GENERIC, ``custom_mode`` a
  :class:`~offboard.mavlink.generic_autopilot.GenericMode` (with
  MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), ``system_status`` STANDBY disarmed, ACTIVE armed in
  OFFBOARD / LAND / HOLD, CRITICAL in FAILSAFE_LAND, EMERGENCY while CRASHED (disarmed after
  a crash, until the next accepted arm).
* Motor commands (SET_ACTUATOR_CONTROL_TARGET) count only when addressed exactly to the
  vehicle (target system and component); they are decoded with
  :func:`offboard.mavlink.motors.decode_controls` (actuator 0..1 of the config's motor
  maximum, or rad/s); an invalid one is refused and counted, never applied. A valid one
  keeps the *command stream* live whatever the vehicle does with it; it is applied only while
  armed in OFFBOARD, and then held (zero-order) until the next one. While disarmed, idle
  (all-zero) commands are counted quietly, others are refused with a rate-limited
  STATUSTEXT; in LAND, HOLD and FAILSAFE_LAND they are ignored (counted, rate-limited
  "cmd ignored, <mode>").
* In lockstep, a command counts for the current step only when ``time_usec`` equals
  ``time_boot_ms * 1000`` of the state just published; other stamps are stale and ignored
  (they do not feed the stream). In real time, a stamp older than the last applied one is
  stale. Every matching command advances the lockstep, armed or not.
* The command stream is live when its last valid command is at most ``command_timeout_s``
  old and it has run without a longer gap for at least ``arm_stream_s`` (sim time).
  Arming needs it (else COMMAND_ACK DENIED and "Arming denied: no offboard command
  stream"), as PX4 needs a setpoint stream before OFFBOARD. Arming while armed is accepted.
* Failsafe: armed in OFFBOARD and no valid command for ``command_timeout_s`` of sim time:
  FAILSAFE_LAND; the internal stabiliser (:mod:`sim.stabiliser`) levels the vehicle and
  descends at ``failsafe_descent_m_s``; at touchdown it disarms and reports the touchdown
  speed. The failsafe is latched until a disarm or an accepted DO_SET_MODE OFFBOARD.
* Modes on request (COMMAND_LONG, answered with COMMAND_ACK): MAV_CMD_NAV_LAND (airborne:
  LAND, hold x/y and descend at ``land_descent_m_s``, disarm at touchdown; on the ground:
  disarm at once), MAV_CMD_NAV_LOITER_UNLIM or MAV_CMD_DO_SET_MODE HOLD (airborne: HOLD
  the point where the mode was entered), MAV_CMD_DO_SET_MODE OFFBOARD (armed and the stream
  live; leaves HOLD, LAND and FAILSAFE_LAND). Other DO_SET_MODE values, and LAND or HOLD
  in FAILSAFE_LAND (latched), are DENIED; every refusal says why in a STATUSTEXT. Every
  change of ``custom_mode`` is counted and reported by exactly one STATUSTEXT.
* Crash: a touchdown faster than ``max_touchdown_speed_m_s`` is reported ("CRASH: ..."),
  disarms the vehicle and sets CRASHED until the next accepted arm.
* A vehicle that starts in the air (the paper's hover at 10 m) is frozen, hovering, until it
  is first armed: a convenience so that a controller can connect at leisure. On the ground it
  simply sits. Sim time runs (and the stream builds up) while it is frozen.
* Disarming in flight needs the force value (param2 = 21196); the motors then stop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from offboard.config import Config
from offboard.core.frames import mavlink_from_state
from offboard.core.model import N_INPUTS, FloatArray, X, Y, Z, hover_trim
from offboard.errors import MessageError
from offboard.mavlink.generic_autopilot import OWN_CONTROL_MODES, GenericMode, generic_mode_name
from offboard.mavlink.messages import (
    ActuatorTarget,
    BadFrame,
    CommandAck,
    CommandLong,
    EscStatus,
    Heartbeat,
    Message,
    OtherMessage,
    Peer,
    StampedAttitude,
    StampedPosition,
    StatusText,
    SysStatus,
)
from offboard.mavlink.messages.enums import (
    ARM_FORCE_MAGIC,
    MAV_AUTOPILOT_GENERIC,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
    MAV_STATE_STANDBY,
    MAV_TYPE_QUADROTOR,
)
from offboard.mavlink.messages.enums import MSG_ID_ATTITUDE as MSG_ATTITUDE
from offboard.mavlink.messages.enums import MSG_ID_ESC_STATUS as MSG_ESC_STATUS
from offboard.mavlink.messages.enums import MSG_ID_HEARTBEAT as MSG_HEARTBEAT
from offboard.mavlink.messages.enums import MSG_ID_LOCAL_POSITION_NED as MSG_LOCAL_POSITION_NED
from offboard.mavlink.messages.enums import MSG_ID_SYS_STATUS as MSG_SYS_STATUS
from offboard.mavlink.messages.mission import Incoming
from offboard.mavlink.motors import decode_controls
from sim.config import EmulatorConfig
from sim.plant import Plant
from sim.plant_setup import PlantSetup
from sim.stabiliser import Stabiliser

Inbound = Message | Incoming | BadFrame | OtherMessage
"""What :meth:`Vehicle.handle` takes (it acts on COMMAND_LONG, SET_ACTUATOR_CONTROL_TARGET,
HEARTBEAT and bad frames, and ignores the rest)."""
Outbound = (
    Heartbeat | StampedAttitude | StampedPosition | EscStatus | SysStatus | CommandAck | StatusText
)
"""What :meth:`Vehicle.drain` returns."""

STATE_MESSAGES = (MSG_ATTITUDE, MSG_LOCAL_POSITION_NED, MSG_ESC_STATUS)
RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
REPEAT_TEXT_US = 1_000_000
"""A repeated refusal is reported at most once per this much sim time, us."""
MIN_INTERVAL_US = 1000
ARM_DENIED_TEXT = "Arming denied: no offboard command stream"
"""The STATUSTEXT of an arm request refused for want of a live command stream."""


@dataclass(frozen=True)
class VehicleSettings:
    """What the vehicle core needs from the configuration (times in integer microseconds).

    Attributes:
        system_id, component_id: the vehicle's MAVLink ids.
        lockstep: lockstep clock (state messages per step, not on a schedule).
        period_us: lockstep step, the control period Ts, us.
        physics_step_us: plant step and failsafe stabiliser period, us.
        command_timeout_us: command-loss failsafe delay and the longest gap of a live
            command stream, us.
        arm_stream_us: how long the command stream must have run to arm, us.
        telemetry_interval_us: default ATTITUDE / LOCAL_POSITION_NED interval, us.
        esc_interval_us: default ESC_STATUS interval, us.
        failsafe_descent_m_s: failsafe descent speed, m/s.
        land_descent_m_s: LAND (MAV_CMD_NAV_LAND) descent speed, m/s.
        max_touchdown_speed_m_s: faster touchdowns are reported as crashes, m/s.
        motor_channels: controls[] index of motors 1..4.
        command_max_rad_s: per-motor speed that actuator value 1.0 means (config), rad/s.
    """

    system_id: int
    component_id: int
    lockstep: bool
    period_us: int
    physics_step_us: int
    command_timeout_us: int
    arm_stream_us: int
    telemetry_interval_us: int
    esc_interval_us: int
    failsafe_descent_m_s: float
    land_descent_m_s: float
    max_touchdown_speed_m_s: float
    motor_channels: tuple[int, int, int, int]
    command_max_rad_s: tuple[float, ...]

    @classmethod
    def from_config(
        cls,
        config: Config,
        emulator: EmulatorConfig | None = None,
        *,
        lockstep: bool | None = None,
    ) -> VehicleSettings:
        """Settings from the flight config and the emulator's (default: built-in defaults);
        ``lockstep`` overrides ``emulator.clock``."""
        emu = EmulatorConfig() if emulator is None else emulator
        return cls(
            system_id=emu.system_id,
            component_id=emu.component_id,
            lockstep=emu.clock == "lockstep" if lockstep is None else lockstep,
            period_us=round(config.mpc.period_s * 1e6),
            physics_step_us=round(emu.physics_step_s * 1e6),
            command_timeout_us=round(emu.command_timeout_s * 1e6),
            arm_stream_us=round(emu.arm_stream_s * 1e6),
            telemetry_interval_us=round(1e6 / emu.telemetry_rate_hz),
            esc_interval_us=round(1e6 / emu.esc_rate_hz),
            failsafe_descent_m_s=emu.failsafe_descent_m_s,
            land_descent_m_s=emu.land_descent_m_s,
            max_touchdown_speed_m_s=emu.max_touchdown_speed_m_s,
            motor_channels=config.daemon.motor_channels,
            command_max_rad_s=config.vehicle.motor_max_rad_s,
        )


@dataclass
class Counters:
    """What the vehicle has received and done with it.

    Attributes:
        accepted: motor commands applied (armed, OFFBOARD).
        refused_invalid: motor commands that did not decode (never applied).
        refused_disarmed: non-idle motor commands while disarmed.
        idle_disarmed: idle (all-zero) motor commands while disarmed (the pre-arm stream).
        refused_failsafe: motor commands ignored in FAILSAFE_LAND.
        refused_mode: motor commands ignored in LAND or HOLD.
        not_addressed: commands for another system or component.
        stale: motor commands with a stale stamp.
        bad_frames: datagrams that did not decode.
        lockstep_timeouts: lockstep steps advanced without a matching command.
        arms_accepted: arm requests that armed the vehicle (not repeats while armed).
        arms_refused: arm requests denied (no live command stream).
        failsafes: times the command-loss failsafe engaged.
        crashes: touchdowns faster than ``max_touchdown_speed_m_s``.
        mode_changes: changes of HEARTBEAT.custom_mode.
    """

    accepted: int = 0
    refused_invalid: int = 0
    refused_disarmed: int = 0
    idle_disarmed: int = 0
    refused_failsafe: int = 0
    refused_mode: int = 0
    not_addressed: int = 0
    stale: int = 0
    bad_frames: int = 0
    lockstep_timeouts: int = 0
    arms_accepted: int = 0
    arms_refused: int = 0
    failsafes: int = 0
    crashes: int = 0
    mode_changes: int = 0


@dataclass(frozen=True)
class StepRecord:
    """One physics step, for the log: true state after it, what was commanded and spun.

    Attributes:
        time_s: sim time at the end of the step, s.
        armed, failsafe: vehicle status during the step (failsafe: in FAILSAFE_LAND).
        mode: HEARTBEAT.custom_mode during the step (a GenericMode value).
        state: true model-frame state.
        command_rad_s: rotor speeds requested of the plant, rad/s.
        omega_rad_s: actual rotor speeds (after limits, delay, lag), rad/s.
    """

    time_s: float
    armed: bool
    failsafe: bool
    mode: int
    state: FloatArray
    command_rad_s: FloatArray
    omega_rad_s: FloatArray


@dataclass
class _Schedule:
    """Periodic messages: interval (us, ``None`` = off) and next due time per message id."""

    interval_us: dict[int, int | None]
    default_us: dict[int, int | None]
    next_us: dict[int, int] = field(default_factory=dict)

    def due(self, now_us: int, ids: tuple[int, ...]) -> list[int]:
        """Ids among ``ids`` due at ``now_us``; their next time moves one interval on."""
        out = []
        for msg_id in ids:
            interval = self.interval_us.get(msg_id)
            if interval is None:
                continue
            next_us = self.next_us.get(msg_id, now_us)
            if now_us >= next_us:
                out.append(msg_id)
                next_us += interval
                self.next_us[msg_id] = next_us if next_us > now_us else now_us + interval
        return out


@dataclass
class CommandStream:
    """The offboard command stream: when its current run began and its latest command.

    A valid motor command addressed to the vehicle is :meth:`seen`; a gap longer than
    ``timeout_us`` ends a run and the next command starts a new one.

    Attributes:
        timeout_us: the longest gap within a run, us.
        start_us: sim time of the first command of the current run, us (``None``: none yet).
        last_us: sim time of the latest command, us (``None``: none yet).
    """

    timeout_us: int
    start_us: int | None = None
    last_us: int | None = None

    def seen(self, now_us: int) -> None:
        """A valid command at sim time ``now_us``, us."""
        if self.start_us is None or self.last_us is None or now_us - self.last_us > self.timeout_us:
            self.start_us = now_us
        self.last_us = now_us

    def age_us(self, now_us: int) -> int | None:
        """How long ago the latest command came, us (``None``: never)."""
        return None if self.last_us is None else now_us - self.last_us

    def live(self, now_us: int, min_duration_us: int) -> bool:
        """Whether the stream is live at ``now_us``: the latest command at most
        ``timeout_us`` old and the run at least ``min_duration_us`` long, us."""
        if self.start_us is None or self.last_us is None:
            return False
        return (
            now_us - self.last_us <= self.timeout_us and now_us - self.start_us >= min_duration_us
        )


class Vehicle:
    """The emulated quadrotor and its autopilot.

    Args:
        settings: identity, clock and timing.
        setup: nominal and true vehicle, plant options, initial state.
        recorder: called with a :class:`StepRecord` after every physics step (the log).
    """

    def __init__(
        self,
        settings: VehicleSettings,
        setup: PlantSetup,
        recorder: Callable[[StepRecord], None] | None = None,
    ):
        self.settings = settings
        self.nominal = setup.nominal
        self.plant = Plant(setup.true, setup.initial_state, setup.options)
        self.counters = Counters()
        self.time_us = 0
        self.armed = False
        self.mode = GenericMode.OFFBOARD
        """What the autopilot does (HEARTBEAT.custom_mode)."""
        self.frozen = not self.plant.landed
        """Started in the air and never armed: the plant does not move."""
        self.touchdown_speeds_m_s: list[float] = []
        """Vertical speed of every reported touchdown, m/s (> 0 down)."""
        self.failsafe_touchdown_m_s: float | None = None
        """Touchdown speed of the last failsafe landing, m/s."""
        self.stream = CommandStream(settings.command_timeout_us)
        """The offboard command stream (arming and DO_SET_MODE OFFBOARD need it live)."""
        self._recorder = recorder
        self._stabiliser = Stabiliser(setup.nominal)
        self._held_rad_s = np.zeros(N_INPUTS)
        self._applied_rad_s = np.zeros(N_INPUTS)
        self._target_m = (0.0, 0.0, 0.0)
        """HOLD: the point held; LAND: x, y of the spot (world NWU, m)."""
        self._last_stamp_us = -1
        self._seen_touchdowns = 0
        self._peers: set[Peer] = set()
        self.identity = Peer(settings.system_id, settings.component_id)
        self._text_times_us: dict[str, int] = {}
        self._outbox: list[Outbound] = []
        self._measured: tuple[int, FloatArray] | None = None
        state_interval = None if settings.lockstep else settings.telemetry_interval_us
        esc_interval = None if settings.lockstep else settings.esc_interval_us
        defaults: dict[int, int | None] = {
            MSG_HEARTBEAT: 1_000_000,
            MSG_SYS_STATUS: 1_000_000,
            MSG_ATTITUDE: state_interval,
            MSG_LOCAL_POSITION_NED: state_interval,
            MSG_ESC_STATUS: esc_interval,
        }
        self._schedule = _Schedule(interval_us=dict(defaults), default_us=defaults)
        clock = "lockstep" if settings.lockstep else "real time"
        where = "in the air (frozen until armed)" if self.frozen else "on the ground"
        self._text(MAV_SEVERITY_INFO, f"emulator up, {clock}, {where}")

    # ------------------------------------------------------------------ time and state
    @property
    def time_boot_ms(self) -> int:
        """Sim time in whole milliseconds (what ATTITUDE / LOCAL_POSITION_NED carry)."""
        return (self.time_us + 500) // 1000

    @property
    def expected_stamp_us(self) -> int:
        """Lockstep: the ``time_usec`` a command for the current state must carry."""
        return self.time_boot_ms * 1000

    @property
    def failsafe(self) -> bool:
        """Whether the command-loss failsafe has the vehicle (FAILSAFE_LAND)."""
        return self.mode == GenericMode.FAILSAFE_LAND

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode: the :class:`GenericMode`."""
        return int(self.mode)

    @property
    def system_status(self) -> int:
        """HEARTBEAT.system_status (MAV_STATE)."""
        if self.mode == GenericMode.CRASHED:
            return MAV_STATE_EMERGENCY
        if not self.armed:
            return MAV_STATE_STANDBY
        if self.failsafe:
            return MAV_STATE_CRITICAL
        return MAV_STATE_ACTIVE

    def stream_live(self) -> bool:
        """Whether the offboard command stream is live now (arming needs it)."""
        return self.stream.live(self.time_us, self.settings.arm_stream_us)

    def measured_state(self) -> FloatArray:
        """The reported (noisy) state, sampled once per sim time instant."""
        if self._measured is None or self._measured[0] != self.time_us:
            self._measured = (self.time_us, self.plant.measure())
        return self._measured[1]

    def drain(self) -> list[Outbound]:
        """Messages produced since the last call, oldest first."""
        out, self._outbox = self._outbox, []
        return out

    # ------------------------------------------------------------------ telemetry
    def publish_state(self) -> None:
        """Queue ATTITUDE, LOCAL_POSITION_NED (same time_boot_ms) and ESC_STATUS now."""
        for msg_id in STATE_MESSAGES:
            self._outbox.append(self._message(msg_id))

    def periodic(self, now_us: int) -> None:
        """Queue the scheduled messages due at ``now_us``.

        In real time ``now_us`` is sim time and every message is scheduled; in lockstep it is
        the wall clock since start and only HEARTBEAT and SYS_STATUS are (state messages are
        published once per step by :meth:`publish_state`).
        """
        for msg_id in self._schedule.due(now_us, self._scheduled_ids()):
            self._outbox.append(self._message(msg_id))

    def next_due_us(self) -> int | None:
        """Earliest time a scheduled message is due (``periodic``'s clock), or ``None``."""
        times = [
            self._schedule.next_us.get(i, 0)
            for i in self._scheduled_ids()
            if self._schedule.interval_us.get(i) is not None
        ]
        return min(times) if times else None

    def _scheduled_ids(self) -> tuple[int, ...]:
        ids = (MSG_HEARTBEAT, MSG_SYS_STATUS)
        return ids if self.settings.lockstep else ids + STATE_MESSAGES

    def _message(self, msg_id: int) -> Outbound:
        if msg_id == MSG_HEARTBEAT:
            return self.heartbeat()
        if msg_id == MSG_SYS_STATUS:
            c = self.counters
            return SysStatus(
                errors_comm=c.bad_frames,
                errors_count1=c.refused_invalid,
                errors_count2=c.refused_disarmed + c.refused_failsafe + c.refused_mode,
                errors_count3=c.not_addressed + c.stale,
                errors_count4=c.lockstep_timeouts,
            )
        if msg_id == MSG_ESC_STATUS:
            omega = np.zeros(N_INPUTS) if self.frozen else self.plant.omega_rad_s
            # slot j is the ESC on output j: motor i+1's speed goes to its channel's slot
            rpm = [0, 0, 0, 0]
            for w, channel in zip(omega, self.settings.motor_channels, strict=True):
                if channel < len(rpm):
                    rpm[channel] = round(float(w) * RAD_S_TO_RPM)
            return EscStatus(time_usec=self.time_us, rpm=(rpm[0], rpm[1], rpm[2], rpm[3]))
        attitude, position = mavlink_from_state(self.measured_state())
        if msg_id == MSG_ATTITUDE:
            return StampedAttitude(self.time_boot_ms, attitude)
        return StampedPosition(self.time_boot_ms, position)

    def heartbeat(self) -> Heartbeat:
        """The current HEARTBEAT."""
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= MAV_MODE_FLAG_SAFETY_ARMED
        return Heartbeat(
            self.identity,
            MAV_TYPE_QUADROTOR,
            MAV_AUTOPILOT_GENERIC,
            base,
            self.custom_mode,
            self.system_status,
        )

    # ------------------------------------------------------------------ inputs
    def handle(self, message: Inbound) -> bool:
        """React to one decoded message.

        Returns:
            ``True`` when it is a motor command addressed to the vehicle whose stamp matches
            the current lockstep step (it then counts for the step, applied or not).
        """
        if isinstance(message, ActuatorTarget):
            return self._actuator(message)
        if isinstance(message, CommandLong):
            self._command_long(message)
        elif isinstance(message, BadFrame):
            self.counters.bad_frames += 1
            self._repeated("bad", MAV_SEVERITY_WARNING, f"{self.counters.bad_frames} bad frames")
        elif isinstance(message, Heartbeat) and message.source not in self._peers:
            self._peers.add(message.source)
            src = message.source
            self._outbox.append(self.heartbeat())  # answer a new peer at once
            if self.settings.lockstep:
                self.publish_state()  # and show it the state that waits for a command
            self._text(MAV_SEVERITY_INFO, f"peer {src.system_id}/{src.component_id} seen")
        return False

    def _addressed(self, target: Peer, exact: bool) -> bool:
        s = self.settings
        if exact:
            return target == self.identity
        return target.system_id in (0, s.system_id) and target.component_id in (0, s.component_id)

    def _actuator(self, message: ActuatorTarget) -> bool:
        if not self._addressed(message.target, exact=True):
            self.counters.not_addressed += 1
            return False
        if self.settings.lockstep:
            if message.time_usec != self.expected_stamp_us:
                self.counters.stale += 1
                return False
        elif message.time_usec < self._last_stamp_us:
            self.counters.stale += 1
            return False
        try:
            command = decode_controls(
                message.controls,
                message.group_mlx,
                self.settings.motor_channels,
                self.settings.command_max_rad_s,
                message.time_usec,
            )
        except MessageError as err:
            self.counters.refused_invalid += 1
            n = self.counters.refused_invalid
            self._repeated("invalid", MAV_SEVERITY_WARNING, f"cmd refused ({n}): {err}")
            return True
        self.stream.seen(self.time_us)
        c = self.counters
        if not self.armed:
            if all(w == 0.0 for w in command.omega_rad_s):
                c.idle_disarmed += 1  # the stream an autopilot wants before arming: quiet
            else:
                c.refused_disarmed += 1
                n = c.refused_disarmed
                self._repeated("disarmed", MAV_SEVERITY_NOTICE, f"cmd ignored, disarmed ({n})")
            return True
        if self.mode != GenericMode.OFFBOARD:
            if self.failsafe:
                c.refused_failsafe += 1
                n, severity = c.refused_failsafe, MAV_SEVERITY_WARNING
            else:
                c.refused_mode += 1
                n, severity = c.refused_mode, MAV_SEVERITY_NOTICE
            name = generic_mode_name(self.mode)
            self._repeated(f"ignored {name}", severity, f"cmd ignored, {name} ({n})")
            return True
        if c.accepted == 0:
            self._text(MAV_SEVERITY_INFO, "offboard motor commands flowing")
        c.accepted += 1
        self._held_rad_s = np.asarray(command.omega_rad_s, dtype=float)
        self._last_stamp_us = message.time_usec
        return True

    def _command_long(self, message: CommandLong) -> None:
        if not self._addressed(message.target, exact=False):
            self.counters.not_addressed += 1
            return
        command, params = message.command, message.params
        if command == MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm_disarm(params[0], params[1])
        elif command == MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(params[0], params[1])
        elif command == MAV_CMD_NAV_LAND:
            result = self._request_land()
        elif command == MAV_CMD_NAV_LOITER_UNLIM:
            result = self._request_hold()
        elif command == MAV_CMD_DO_SET_MODE:
            result = self._request_mode(params[0], params[1])
        else:
            result = MAV_RESULT_UNSUPPORTED
            self._text(MAV_SEVERITY_NOTICE, f"command {command} unsupported")
        self._outbox.append(CommandAck(self.identity, message.source, command, result))

    def _arm_disarm(self, arm: float, force: float) -> int:
        if arm == 1.0:
            return self._arm()
        if arm != 0.0:
            return self._deny(f"arm/disarm: bad param1 {arm}")
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        if not (self.plant.landed or self.frozen or force == ARM_FORCE_MAGIC):
            return self._deny("disarm refused in flight (force 21196)")
        self._disarm("disarmed" if self.plant.landed else "disarmed in flight (forced)")
        return MAV_RESULT_ACCEPTED

    def _arm(self) -> int:
        if self.armed:
            return MAV_RESULT_ACCEPTED  # in any mode (the failsafe too): nothing changes
        if not self.stream_live():
            self.counters.arms_refused += 1
            return self._deny(ARM_DENIED_TEXT)
        self.armed = True
        self.counters.arms_accepted += 1
        if self.frozen:
            self.frozen = False  # its physics (gust schedules included) start now
        airborne = not self.plant.landed
        self._held_rad_s = hover_trim(self.nominal)[1] if airborne else np.zeros(N_INPUTS)
        self._stabiliser.reset()
        if self.mode != GenericMode.OFFBOARD:  # CRASHED: cleared by the arm
            self._change_mode(GenericMode.OFFBOARD, MAV_SEVERITY_INFO, "armed")
        else:
            self._text(MAV_SEVERITY_INFO, "armed")
        return MAV_RESULT_ACCEPTED

    def _disarm(
        self,
        reason: str,
        mode: GenericMode = GenericMode.OFFBOARD,
        severity: int = MAV_SEVERITY_INFO,
    ) -> None:
        """Stop the motors; ``mode`` afterwards (OFFBOARD: waiting; CRASHED); one text."""
        self.armed = False
        self._held_rad_s = np.zeros(N_INPUTS)
        if self.mode != mode:
            self._change_mode(mode, severity, reason)
        else:
            self._text(severity, reason)

    def _request_mode(self, base_mode: float, custom_mode: float) -> int:
        """MAV_CMD_DO_SET_MODE: param1 must set the custom-mode bit, param2 the mode."""
        custom = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if not (math.isfinite(base_mode) and base_mode.is_integer() and int(base_mode) & custom):
            return self._deny(f"mode denied: param1 {base_mode:g} not custom")
        if custom_mode == GenericMode.HOLD:
            return self._request_hold()
        if custom_mode == GenericMode.OFFBOARD:
            return self._request_offboard()
        return self._deny(f"mode {custom_mode:g} denied: offboard or hold only")

    def _request_offboard(self) -> int:
        if not self.armed:
            return self._deny("mode offboard denied: disarmed")
        if not self.stream_live():
            return self._deny("mode offboard denied: no command stream")
        if self.mode != GenericMode.OFFBOARD:
            # Until the next command: what the stabiliser gave last (no step in thrust).
            self._held_rad_s = self._applied_rad_s.copy()
            self._change_mode(GenericMode.OFFBOARD, MAV_SEVERITY_INFO, "mode offboard")
        return MAV_RESULT_ACCEPTED

    def _request_hold(self) -> int:
        if not self.armed:
            return self._deny("mode hold denied: disarmed")
        if self.failsafe:
            return self._deny("mode hold denied: failsafe latched")
        if self.plant.landed:
            return self._deny("mode hold denied: on the ground")
        if self.mode != GenericMode.HOLD:
            self._take_over(GenericMode.HOLD)
        return MAV_RESULT_ACCEPTED

    def _request_land(self) -> int:
        if not self.armed:
            return self._deny("land denied: disarmed")
        if self.failsafe:
            return self._deny("land denied: failsafe latched")
        if self.plant.landed:
            self._disarm("on the ground, disarmed")
        elif self.mode != GenericMode.LAND:
            self._take_over(GenericMode.LAND)
        return MAV_RESULT_ACCEPTED

    def _take_over(self, mode: GenericMode) -> None:
        """The stabiliser flies ``mode`` (LAND, HOLD) from the point where it is now."""
        state = self.plant.state
        self._target_m = (float(state[X]), float(state[Y]), float(state[Z]))
        if self.mode not in OWN_CONTROL_MODES:
            self._stabiliser.reset()  # from offboard; between its own modes it keeps going
        self._change_mode(mode, MAV_SEVERITY_INFO, f"mode {generic_mode_name(mode)}")

    def _change_mode(self, mode: GenericMode, severity: int, text: str) -> None:
        """Every change of custom_mode: counted, and said in exactly one STATUSTEXT."""
        self.mode = mode
        self.counters.mode_changes += 1
        self._text(severity, text)

    def _deny(self, text: str) -> int:
        """Refuse a request, saying why."""
        self._text(MAV_SEVERITY_WARNING, text)
        return MAV_RESULT_DENIED

    def _set_interval(self, msg_id_param: float, interval_param: float) -> int:
        msg_id = round(msg_id_param) if math.isfinite(msg_id_param) else -1
        if msg_id not in self._schedule.default_us or not math.isfinite(interval_param):
            return MAV_RESULT_UNSUPPORTED if math.isfinite(interval_param) else MAV_RESULT_DENIED
        interval_us = round(interval_param)
        if interval_us == -1:
            self._schedule.interval_us[msg_id] = None
        elif interval_us == 0:
            self._schedule.interval_us[msg_id] = self._schedule.default_us[msg_id]
        elif interval_us >= MIN_INTERVAL_US:
            self._schedule.interval_us[msg_id] = interval_us
            self._schedule.next_us.pop(msg_id, None)
        else:
            return MAV_RESULT_DENIED
        self._text(MAV_SEVERITY_INFO, f"msg {msg_id} interval {interval_us} us")
        return MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ dynamics
    def step(self, duration_us: int) -> None:
        """Advance sim time by ``duration_us`` in physics steps, flying what is in force."""
        steps = max(1, round(duration_us / self.settings.physics_step_us))
        start_us = self.time_us
        for i in range(steps):
            end_us = start_us + (duration_us * (i + 1)) // steps
            self._physics_step(end_us - self.time_us)

    def lockstep_timeout(self) -> None:
        """Lockstep: no matching command came in time; the step is advanced without one."""
        self.counters.lockstep_timeouts += 1

    def _physics_step(self, dt_us: int) -> None:
        dt_s = dt_us * 1e-6
        s = self.settings
        lost_us = self.stream.age_us(self.time_us)
        if (
            self.armed
            and self.mode == GenericMode.OFFBOARD
            and (lost_us is None or lost_us > s.command_timeout_us)
        ):
            self._engage_failsafe(lost_us)
        state = self.plant.state
        if not self.armed:
            command = np.zeros(N_INPUTS)
        elif self.mode == GenericMode.FAILSAFE_LAND:
            command = self._stabiliser.command(state, s.failsafe_descent_m_s, dt_s)
        elif self.mode == GenericMode.LAND:
            spot = (self._target_m[0], self._target_m[1])
            command = self._stabiliser.land(state, spot, s.land_descent_m_s, dt_s)
        elif self.mode == GenericMode.HOLD:
            command = self._stabiliser.hold(state, self._target_m, dt_s)
        else:
            command = self._held_rad_s
        self._applied_rad_s = np.array(command, dtype=float)
        if not self.frozen:
            self.plant.advance(command, dt_s)
        self.time_us += dt_us
        self._check_touchdowns()
        if self._recorder is not None:
            self._recorder(
                StepRecord(
                    time_s=self.time_us * 1e-6,
                    armed=self.armed,
                    failsafe=self.failsafe,
                    mode=self.custom_mode,
                    state=self.plant.state.copy(),
                    command_rad_s=self._applied_rad_s.copy(),
                    omega_rad_s=self.plant.omega_rad_s.copy(),
                )
            )

    def _engage_failsafe(self, lost_us: int | None) -> None:
        self.counters.failsafes += 1
        self._stabiliser.reset()
        since = "ever" if lost_us is None else f"{lost_us / 1e6:.2f} s"
        self._change_mode(
            GenericMode.FAILSAFE_LAND,
            MAV_SEVERITY_CRITICAL,
            f"FAILSAFE: no command {since}, landing",
        )

    def _check_touchdowns(self) -> None:
        touchdowns = self.plant.touchdowns
        for touchdown in touchdowns[self._seen_touchdowns :]:
            speed = touchdown.descent_speed_m_s
            self.touchdown_speeds_m_s.append(speed)
            limit = self.settings.max_touchdown_speed_m_s
            crash = speed > limit
            if crash:
                self.counters.crashes += 1
                self._text(MAV_SEVERITY_CRITICAL, f"CRASH: touchdown {speed:.2f} m/s > {limit}")
            else:
                self._text(MAV_SEVERITY_INFO, f"touchdown {speed:.2f} m/s")
            if self.failsafe:
                self.failsafe_touchdown_m_s = speed
            if crash:
                reason = "crashed, disarmed" if self.armed else "crashed"
                self._disarm(reason, GenericMode.CRASHED, MAV_SEVERITY_CRITICAL)
            elif self.failsafe:
                self._disarm(f"failsafe landed at {speed:.2f} m/s, disarmed")
            elif self.mode == GenericMode.LAND:
                self._disarm("landed, disarmed")
        self._seen_touchdowns = len(touchdowns)

    # ------------------------------------------------------------------ events
    def _text(self, severity: int, text: str) -> None:
        self._outbox.append(StatusText(severity, text))

    def _repeated(self, kind: str, severity: int, text: str) -> None:
        """A STATUSTEXT for a repeating event, at most once per second of sim time."""
        last = self._text_times_us.get(kind)
        if last is None or self.time_us - last >= REPEAT_TEXT_US:
            self._text_times_us[kind] = self.time_us
            self._text(severity, text)
