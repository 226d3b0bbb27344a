"""The emulated vehicle: pure logic driven by sim time and decoded inputs.

:class:`Vehicle` owns the plant and what every emulated autopilot shares: sim time,
telemetry scheduling, arming and disarming mechanics, touchdowns and crashes, the
stabiliser's own-control behaviours (level and descend, land, hold) and the events reported
as STATUSTEXT. What differs between firmwares is its :class:`~sim.autopilots.base.Autopilot`
personality (:mod:`sim.autopilots`: ``generic``, the default and what the emulator always
was; ``px4``; ``ardupilot``): HEARTBEAT identity and modes, mode changes, arming rules,
which setpoints it takes and how it flies them, its offboard-loss behaviour and its
parameters. It never touches a socket or a clock: the shell (:mod:`sim.emulator`) feeds it
:data:`Inbound` values (decoded by :mod:`offboard.mavlink.codec`), tells it when to advance
simulated time, and sends what :meth:`Vehicle.drain` returns.

Shared by every personality:

* HEARTBEAT ``system_status``: STANDBY disarmed, ACTIVE armed, CRITICAL while the
  personality's failsafe has it, EMERGENCY after a crash (until the next accepted arm).
* Arming (MAV_CMD_COMPONENT_ARM_DISARM): the personality says whether (else COMMAND_ACK
  DENIED and a STATUSTEXT why); arming while armed is accepted. Disarming in flight needs
  the force value (param2 = 21196); the motors then stop.
* MAV_CMD_SET_MESSAGE_INTERVAL; the parameter protocol on the personality's table
  (PARAM_REQUEST_READ / _LIST / PARAM_SET; unknown names unanswered).
* Every change of ``custom_mode`` is counted and reported by exactly one STATUSTEXT.
* Crash: a touchdown faster than ``max_touchdown_speed_m_s`` is reported ("CRASH: ..."),
  disarms the vehicle, EMERGENCY until the next accepted arm.
* A vehicle that starts in the air (the paper's hover at 10 m) is frozen, hovering, until it
  is first armed: a convenience so that a controller can connect at leisure. On the ground it
  simply sits. Sim time runs (and a setpoint stream builds up) while it is frozen.

The generic personality's rules (motor commands, its failsafe, its modes) are in
:mod:`sim.autopilots.generic`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from offboard.config import Config
from offboard.core.frames import mavlink_from_state
from offboard.core.model import N_INPUTS, FloatArray, VehicleParams, X, Y, Z
from offboard.mavlink.messages import (
    ActuatorTarget,
    AttitudeTarget,
    BadFrame,
    CommandAck,
    CommandLong,
    EscStatus,
    Heartbeat,
    Message,
    OtherMessage,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    Peer,
    StampedAttitude,
    StampedPosition,
    StatusText,
    SysStatus,
)
from offboard.mavlink.messages.enums import (
    ARM_FORCE_MAGIC,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_SET_MESSAGE_INTERVAL,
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
from sim.autopilots import make_autopilot, physics_step_for
from sim.autopilots.base import OWN_CONTROL, Autopilot, Behaviour
from sim.autopilots.generic import ARM_DENIED_TEXT
from sim.autopilots.param_table import parse_assignments
from sim.autopilots.stream import CommandStream
from sim.config import EmulatorConfig
from sim.plant import Plant
from sim.plant_setup import PlantSetup, plant_setup
from sim.stabiliser import Stabiliser

Inbound = Message | Incoming | BadFrame | OtherMessage
"""What :meth:`Vehicle.handle` takes (it acts on COMMAND_LONG, SET_ACTUATOR_CONTROL_TARGET,
SET_ATTITUDE_TARGET, the PARAM_* requests, HEARTBEAT and bad frames, and ignores the rest)."""
Outbound = (
    Heartbeat
    | StampedAttitude
    | StampedPosition
    | EscStatus
    | SysStatus
    | CommandAck
    | StatusText
    | ParamValue
)
"""What :meth:`Vehicle.drain` returns."""

STATE_MESSAGES = (MSG_ATTITUDE, MSG_LOCAL_POSITION_NED, MSG_ESC_STATUS)
RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
REPEAT_TEXT_US = 1_000_000
"""A repeated refusal is reported at most once per this much sim time, us."""
MIN_INTERVAL_US = 1000


@dataclass(frozen=True)
class VehicleSettings:
    """What the vehicle core needs from the configuration (times in integer microseconds).

    Attributes:
        system_id, component_id: the vehicle's MAVLink ids.
        lockstep: lockstep clock (state messages per step, not on a schedule).
        period_us: lockstep step, the control period Ts, us.
        physics_step_us: plant step, failsafe stabiliser and inner-loop period, us
            (:func:`sim.autopilots.physics_step_for`: the configured one for the generic
            autopilot, at most 2.5 ms for px4 and ardupilot).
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
            physics_step_us=round(physics_step_for(emu) * 1e6),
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
        refused_mode: setpoints ignored in a mode that does not take them (generic: LAND or
            HOLD).
        refused_unsupported: setpoint messages the personality does not take at all (px4:
            SET_ACTUATOR_CONTROL_TARGET).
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
    refused_unsupported: int = 0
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


class Vehicle:
    """The emulated quadrotor and its autopilot.

    Args:
        settings: identity, clock and timing.
        setup: nominal and true vehicle, plant options, initial state.
        recorder: called with a :class:`StepRecord` after every physics step (the log).
        autopilot: the personality (default: the generic one, from ``settings``).
    """

    def __init__(
        self,
        settings: VehicleSettings,
        setup: PlantSetup,
        recorder: Callable[[StepRecord], None] | None = None,
        autopilot: Autopilot | None = None,
    ):
        self.settings = settings
        self.nominal: VehicleParams = setup.nominal
        self.plant = Plant(setup.true, setup.initial_state, setup.options)
        self.autopilot = autopilot or make_autopilot("generic", settings, setup.nominal)
        """The personality: what differs between firmwares."""
        self.counters = Counters()
        self.time_us = 0
        self.armed = False
        self._mode: int = self.autopilot.initial_mode
        self.crashed = False
        """A crash happened since the last accepted arm (system_status EMERGENCY)."""
        self.frozen = not self.plant.landed
        """Started in the air and never armed: the plant does not move."""
        self.touchdown_speeds_m_s: list[float] = []
        """Vertical speed of every reported touchdown, m/s (> 0 down)."""
        self.failsafe_touchdown_m_s: float | None = None
        """Touchdown speed of the last failsafe landing, m/s."""
        self._recorder = recorder
        self._stabiliser = Stabiliser(setup.nominal)
        self.applied_rad_s = np.zeros(N_INPUTS)
        """Rotor speeds commanded over the last physics step, rad/s."""
        self._target_m = (0.0, 0.0, 0.0)
        """HOLD: the point held; LAND: x, y of the spot (world NWU, m)."""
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
        self.text(MAV_SEVERITY_INFO, f"emulator up, {clock}, {where}")

    # ------------------------------------------------------------------ time and state
    @property
    def time_boot_ms(self) -> int:
        """Sim time in whole milliseconds (what ATTITUDE / LOCAL_POSITION_NED carry)."""
        return (self.time_us + 500) // 1000

    @property
    def expected_stamp_us(self) -> int:
        """Lockstep: the ``time_usec`` a motor command for the current state must carry
        (a SET_ATTITUDE_TARGET carries ``time_boot_ms``)."""
        return self.time_boot_ms * 1000

    @property
    def lockstep(self) -> bool:
        """Whether the clock is lockstep."""
        return self.settings.lockstep

    @property
    def mode(self) -> int:
        """What the autopilot does: HEARTBEAT.custom_mode (a GenericMode for the generic)."""
        return self._mode

    @property
    def stream(self) -> CommandStream | None:
        """The personality's offboard setpoint stream, if it keeps one."""
        stream = getattr(self.autopilot, "stream", None)
        return stream if isinstance(stream, CommandStream) else None

    @property
    def failsafe(self) -> bool:
        """Whether the personality's offboard-loss failsafe has the vehicle."""
        return self.autopilot.failsafe(self._mode)

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode."""
        return int(self._mode)

    @property
    def system_status(self) -> int:
        """HEARTBEAT.system_status (MAV_STATE)."""
        if self.crashed:
            return MAV_STATE_EMERGENCY
        if not self.armed:
            return MAV_STATE_STANDBY
        if self.failsafe:
            return MAV_STATE_CRITICAL
        return MAV_STATE_ACTIVE

    def stream_live(self) -> bool:
        """Whether the offboard setpoint stream is live now (arming needs it)."""
        return self.autopilot.stream_live(self)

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
                errors_count2=c.refused_disarmed
                + c.refused_failsafe
                + c.refused_mode
                + c.refused_unsupported,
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
        base = self.autopilot.base_mode_flags()
        if self.armed:
            base |= MAV_MODE_FLAG_SAFETY_ARMED
        return Heartbeat(
            self.identity,
            MAV_TYPE_QUADROTOR,
            self.autopilot.autopilot_type,
            base,
            self.custom_mode,
            self.system_status,
        )

    # ------------------------------------------------------------------ inputs
    def handle(self, message: Inbound) -> bool:
        """React to one decoded message.

        Returns:
            ``True`` when it is a setpoint addressed to the vehicle whose stamp matches the
            current lockstep step (it then counts for the step, applied or not).
        """
        if isinstance(message, ActuatorTarget):
            return self.autopilot.actuator_target(self, message)
        if isinstance(message, AttitudeTarget):
            return self.autopilot.attitude_target(self, message)
        if isinstance(message, CommandLong):
            self._command_long(message)
        elif isinstance(message, ParamRequestRead | ParamRequestList | ParamSet):
            self._param(message)
        elif isinstance(message, BadFrame):
            self.counters.bad_frames += 1
            self.repeated("bad", MAV_SEVERITY_WARNING, f"{self.counters.bad_frames} bad frames")
        elif isinstance(message, Heartbeat) and message.source not in self._peers:
            self._peers.add(message.source)
            src = message.source
            self._outbox.append(self.heartbeat())  # answer a new peer at once
            if self.settings.lockstep:
                self.publish_state()  # and show it the state that waits for a command
            self.text(MAV_SEVERITY_INFO, f"peer {src.system_id}/{src.component_id} seen")
        return False

    def _addressed(self, target: Peer) -> bool:
        s = self.settings
        return target.system_id in (0, s.system_id) and target.component_id in (0, s.component_id)

    def _param(self, message: ParamRequestRead | ParamRequestList | ParamSet) -> None:
        if not self._addressed(message.target):
            self.counters.not_addressed += 1
            return
        table = self.autopilot.params
        if isinstance(message, ParamRequestRead):
            out = table.read(self.identity, message.param_id, message.index)
        elif isinstance(message, ParamRequestList):
            out = table.list_all(self.identity)
        else:
            out = table.write(self.identity, message)
        self._outbox.extend(out)

    def _command_long(self, message: CommandLong) -> None:
        if not self._addressed(message.target):
            self.counters.not_addressed += 1
            return
        command, params = message.command, message.params
        result: int | None
        if command == MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm_disarm(params[0], params[1])
        elif command == MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(params[0], params[1])
        else:
            result = self.autopilot.command(self, message)
            if result is None:
                result = MAV_RESULT_UNSUPPORTED
                self.text(MAV_SEVERITY_NOTICE, f"command {command} unsupported")
        self._outbox.append(CommandAck(self.identity, message.source, command, result))

    def _arm_disarm(self, arm: float, force: float) -> int:
        if arm == 1.0:
            return self._arm()
        if arm != 0.0:
            return self.deny(f"arm/disarm: bad param1 {arm}")
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        if not (self.plant.landed or self.frozen or force == ARM_FORCE_MAGIC):
            return self.deny("disarm refused in flight (force 21196)")
        self.disarm("disarmed" if self.plant.landed else "disarmed in flight (forced)")
        return MAV_RESULT_ACCEPTED

    def _arm(self) -> int:
        if self.armed:
            return MAV_RESULT_ACCEPTED  # in any mode (the failsafe too): nothing changes
        refusal = self.autopilot.arm_refusal(self)
        if refusal is not None:
            self.counters.arms_refused += 1
            return self.deny(refusal)
        self.armed = True
        self.crashed = False
        self.counters.arms_accepted += 1
        if self.frozen:
            self.frozen = False  # its physics (gust schedules included) start now
        self._stabiliser.reset()
        self.autopilot.armed_now(self, airborne=not self.plant.landed)
        return MAV_RESULT_ACCEPTED

    def disarm(
        self,
        reason: str,
        mode: int | None = None,
        severity: int = MAV_SEVERITY_INFO,
    ) -> None:
        """Stop the motors; ``mode`` afterwards (default: the personality's choice); one
        text."""
        self.armed = False
        self.autopilot.disarmed_now(self)
        after = self.autopilot.mode_after_disarm(self._mode) if mode is None else mode
        if self._mode != after:
            self.change_mode(after, severity, reason)
        else:
            self.text(severity, reason)

    def take_over(
        self,
        mode: int,
        severity: int = MAV_SEVERITY_INFO,
        text: str | None = None,
        *,
        reset: bool | None = None,
    ) -> None:
        """The stabiliser flies ``mode`` (land, hold, failsafe) from the point where it is
        now; its memory is reset when it comes from offboard (between its own modes it keeps
        going) or as ``reset`` says; one text (default ``mode <name>``)."""
        state = self.plant.state
        self._target_m = (float(state[X]), float(state[Y]), float(state[Z]))
        from_offboard = self.autopilot.behaviour(self._mode) not in OWN_CONTROL
        if from_offboard if reset is None else reset:
            self._stabiliser.reset()
        if from_offboard:
            self.autopilot.took_over(self)
        label = f"mode {self.autopilot.mode_name(mode)}" if text is None else text
        self.change_mode(mode, severity, label)

    def change_mode(self, mode: int, severity: int, text: str) -> None:
        """Every change of custom_mode: counted, and said in exactly one STATUSTEXT."""
        self._mode = mode
        self.counters.mode_changes += 1
        self.text(severity, text)

    def deny(self, text: str) -> int:
        """Refuse a request, saying why."""
        self.text(MAV_SEVERITY_WARNING, text)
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
        self.text(MAV_SEVERITY_INFO, f"msg {msg_id} interval {interval_us} us")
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
        self.autopilot.before_step(self)
        state = self.plant.state
        behaviour = self.autopilot.behaviour(self._mode) if self.armed else Behaviour.IDLE
        if behaviour == Behaviour.FAILSAFE_DESCEND:
            command = self._stabiliser.command(state, s.failsafe_descent_m_s, dt_s)
        elif behaviour == Behaviour.LAND:
            spot = (self._target_m[0], self._target_m[1])
            command = self._stabiliser.land(state, spot, s.land_descent_m_s, dt_s)
        elif behaviour == Behaviour.HOLD:
            command = self._stabiliser.hold(state, self._target_m, dt_s)
        elif behaviour == Behaviour.OFFBOARD:
            command = self.autopilot.offboard_command(self, state, dt_s)
        else:
            command = np.zeros(N_INPUTS)
        self.applied_rad_s = np.array(command, dtype=float)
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
                    command_rad_s=self.applied_rad_s.copy(),
                    omega_rad_s=self.plant.omega_rad_s.copy(),
                )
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
                self.text(MAV_SEVERITY_CRITICAL, f"CRASH: touchdown {speed:.2f} m/s > {limit}")
            else:
                self.text(MAV_SEVERITY_INFO, f"touchdown {speed:.2f} m/s")
            if self.failsafe:
                self.failsafe_touchdown_m_s = speed
            if crash:
                reason = "crashed, disarmed" if self.armed else "crashed"
                self.crashed = True
                self.disarm(reason, self.autopilot.crashed_mode, MAV_SEVERITY_CRITICAL)
            else:
                self.autopilot.touched_down(self, speed)
        self._seen_touchdowns = len(touchdowns)

    # ------------------------------------------------------------------ events
    def text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT."""
        self._outbox.append(StatusText(severity, text))

    def repeated(self, kind: str, severity: int, text: str) -> None:
        """A STATUSTEXT for a repeating event, at most once per second of sim time."""
        last = self._text_times_us.get(kind)
        if last is None or self.time_us - last >= REPEAT_TEXT_US:
            self._text_times_us[kind] = self.time_us
            self.text(severity, text)


__all__ = [
    "ARM_DENIED_TEXT",
    "CommandStream",
    "Counters",
    "Inbound",
    "Outbound",
    "StepRecord",
    "Vehicle",
    "VehicleSettings",
    "build_vehicle",
]


def build_vehicle(
    config: Config,
    emu: EmulatorConfig,
    settings: VehicleSettings,
    recorder: Callable[[StepRecord], None] | None = None,
) -> Vehicle:
    """The vehicle of ``emu.autopilot`` with ``emu.params``, its plant stepped at
    ``settings.physics_step_us``.

    Raises:
        ConfigError: an unknown parameter or an illegal value for the personality.
    """
    setup = plant_setup(config, emu, settings.physics_step_us / 1e6)
    autopilot = make_autopilot(
        emu.autopilot, settings, setup.nominal, parse_assignments(emu.params)
    )
    return Vehicle(settings, setup, recorder, autopilot)
