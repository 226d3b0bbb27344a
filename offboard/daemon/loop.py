"""The daemon loop: vehicle link + safety + controller + reference, at the control period.

One thread and one ``select`` over the vehicle link, the GCS link and a wake-up descriptor
(signals); nothing busy-waits. Two clocks:

* ``realtime``: a :class:`~offboard.daemon.timing.RateLimiter` ticks every Ts on ``time.monotonic``
  with the latest complete state (ATTITUDE + LOCAL_POSITION_NED with the same stamp);
* ``lockstep``: one tick per new complete state, answered at once with the command stamped
  with that state's time; a state re-sent with an already answered stamp gets the same
  command again (the emulator re-sends when a command was lost).

Every tick: the safety monitor decides (command / hand over), the GCS handler may replace
the reference, the controller steps, the command goes out, then - off the latency path -
the systemd watchdog ping, solver telemetry, the CSV row and any transition's STATUSTEXT.
In real time the state's age handed to the controller is its age from the vehicle's stamp
(:mod:`offboard.daemon.stamp_age`: the wait since arrival plus the time it spent on the link
beyond the quickest datagram), so link jitter is compensated as well as the tick's phase.

Measured rotor speeds (ESC_STATUS, typed by the vehicle link) reach the controller when its
model has rotor states: in real time the latest one younger than :data:`ROTOR_FRESH_PERIODS`
periods (aged from its stamp as the state); in lockstep the newest one stamped before the
state answered (it went out before that state, so it is always in hand: the run stays
deterministic), its age the stamp difference.

Between state arrivals a staleness deadline wakes the loop, so a lost vehicle is reported
``stale_state_periods`` periods after its last state, and the watchdog ping keeps going
while the loop is healthy even with no vehicle.
"""

from __future__ import annotations

import gc
import json
import logging
import math
import select
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from offboard.config import Config
from offboard.core.control.base import ControlInputError, ControlResult, ControlStatus
from offboard.core.control.flight import FlightController
from offboard.core.model import FloatArray, VehicleParams, hover_trim
from offboard.core.safety import Assessment, SafetyEvent, SafetyMonitor, Severity, Verdict
from offboard.core.state import CompleteState, StateAssembler
from offboard.daemon.links import GcsLink, MeasuredRotors, VehicleLink
from offboard.daemon.seams import (
    BasicGcsHandler,
    GcsHandler,
    GcsHandlerFactory,
    ReferenceSource,
    StaticReference,
    TickView,
    reference_from_config,
)
from offboard.daemon.stamp_age import StampAge
from offboard.daemon.timing import LatencyStats, RateLimiter
from offboard.io.flightlog import FlightLog
from offboard.io.notify import Notifier
from offboard.mavlink.messages import (
    CommandAck,
    Heartbeat,
    RawFrame,
    StampedAttitude,
    StampedPosition,
    StatusText,
)
from offboard.mavlink.messages.enums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_RESULT_ACCEPTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_BOOT,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    MSG_ID_ATTITUDE,
    MSG_ID_ESC_STATUS,
    MSG_ID_LOCAL_POSITION_NED,
)
from offboard.mavlink.motors import encode_controls, group_for_mode

_LOG = logging.getLogger("offboard.daemon.loop")

HEARTBEAT_PERIOD_S = 1.0
ARM_RETRY_S = 1.0
ARM_UNANSWERED_RETRY_S = 0.1
"""An arm request without any COMMAND_ACK yet is re-sent this soon, s: on a lossy link a lost
ACK must not keep the daemon silent past the vehicle's command-loss timeout (0.5 s on the
emulator) after it armed. Once the vehicle has answered (even refusing), ARM_RETRY_S."""
ACK_TRUST_S = 1.5
"""After an accepted arm ACK, a disarmed HEARTBEAT older than this is not believed."""
STREAM_REQUEST_TRIES = 3
VEHICLE_RESTART_MS = 1000
"""A state stamp this far behind the last one means the vehicle restarted."""
ROTOR_FRESH_PERIODS = 2.0
"""Measured rotor speeds older than this many control periods are not used."""

EVENTS_KEPT = 1000
"""Latest transitions kept in memory (all of them are logged and counted)."""
STATUS_CODES = {s: i for i, s in enumerate(ControlStatus)}
"""Ladder rung as a number for telemetry (DEBUG_VECT z): optimal 0 .. direct 4."""


@dataclass
class RunSummary:
    """What a run did, for the exit report (JSON) and the tests.

    Times are s, latencies ms. ``counters`` are the safety monitor's.
    """

    clock: str
    ticks: int = 0
    commanded_ticks: int = 0
    flight_time_s: float = 0.0
    wall_time_s: float = 0.0
    flying_wall_s: float = 0.0
    real_time_factor: float = math.nan
    resent_commands: int = 0
    latency_p50_ms: float = math.nan
    latency_p99_ms: float = math.nan
    latency_max_ms: float = math.nan
    processing_p50_ms: float = math.nan
    processing_p99_ms: float = math.nan
    state_age_p50_ms: float = math.nan
    state_age_p99_ms: float = math.nan
    rotor_measurements_used: int = 0
    jitter_p50_ms: float = math.nan
    jitter_p99_ms: float = math.nan
    jitter_max_ms: float = math.nan
    overruns: int = 0
    rx_rejected: int = 0
    rx_bad: int = 0
    counters: dict[str, int] = field(default_factory=dict)
    log_path: str = ""

    def to_json(self) -> str:
        """One line of JSON (NaN as null)."""
        data = {
            k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in asdict(self).items()
        }
        return json.dumps(data, sort_keys=True)


class Daemon:
    """The offboard control loop.

    Args:
        config: the whole configuration.
        vehicle: the vehicle link (opened).
        gcs: the GCS link, or None.
        controller: the control law behind its delay compensation (``make_flight_controller``);
            the tick hands it the state's age (0 in lockstep) and the tick time (flight time
            in lockstep, the monotonic clock in real time).
        notifier: the systemd notifier (a no-op one without NOTIFY_SOCKET).
        flight_log: the CSV log, or None.
        handler_factory: builds the GCS handler (default :class:`BasicGcsHandler`).
        clock: monotonic seconds.
        wakeup_fd: a descriptor made readable to wake the loop (signal wake-up), or None.
    """

    def __init__(
        self,
        config: Config,
        vehicle: VehicleLink,
        gcs: GcsLink | None,
        controller: FlightController,
        notifier: Notifier,
        flight_log: FlightLog | None = None,
        handler_factory: GcsHandlerFactory | None = None,
        clock: Callable[[], float] = time.monotonic,
        wakeup_fd: int | None = None,
    ) -> None:
        self.config = config
        self.vehicle = vehicle
        self._gcs = gcs
        self.controller = controller
        self.notifier = notifier
        self.flight_log = flight_log
        self.clock = clock
        self.wakeup_fd = wakeup_fd
        self.period_s = config.mpc.period_s
        self.lockstep = config.daemon.clock == "lockstep"
        self.safety = SafetyMonitor(config.safety, self.period_s, config.link.heartbeat_timeout_s)
        self.static_reference: ReferenceSource = StaticReference(
            reference_from_config(config.reference)
        )
        params = VehicleParams.from_config(config.vehicle)
        self._u_hover = hover_trim(params, config.mpc.hover_altitude_m)[1]
        self._motor_max = params.motor_max_rad_s
        self._mode = config.daemon.output_mode
        self._group = group_for_mode(self._mode)
        self._channels = config.daemon.motor_channels
        self.latency = LatencyStats()
        self.processing = LatencyStats()
        self.limiter: RateLimiter | None = None
        skew_ms = 0 if self.lockstep else round(self.period_s * 1000 / 2)
        self.assembler = StateAssembler(skew_ms)
        self.latest: CompleteState | None = None
        self.heartbeat: Heartbeat | None = None
        self.heartbeat_s: float | None = None
        self.link_up = False
        self.want_armed = config.daemon.arm_on_start
        self.armed = False
        self._ack_armed_s: float | None = None
        self._next_arm_s = 0.0
        self._arm_answered = False
        """Whether the vehicle acknowledged an arm/disarm request since ``want_armed`` changed."""
        self._refused_autopilots: set[int] = set()
        self._next_heartbeat_s = 0.0
        self._stream_tries = 0
        self._next_stream_s = 0.0
        self._streams_acked = False
        self.commanding = False
        self._answered_stamp_ms: int | None = None
        self._last_command: tuple[int, list[float]] | None = None
        self._u_last: FloatArray | None = None
        self._origin_ms: int | None = None
        self._time_offset_s = 0.0
        self.flight_time_s_value: float | None = None
        self.ticks = 0
        self.commanded_ticks = 0
        self._start_s = clock()
        self._decimation = config.daemon.telemetry_decimation
        self.events: deque[SafetyEvent] = deque(maxlen=EVENTS_KEPT)
        self.resent_commands = 0
        self._first_command_s: float | None = None
        self._next_rejection_log_s = 0.0
        self._to_relay: list[RawFrame] = []
        self.vehicle.measure_rotors(self._channels, self._motor_max)
        self._use_rotors = controller.compensator.rotor_states
        self._rotors: MeasuredRotors | None = None
        self._rotors_s = -math.inf
        """Monotonic arrival of ``_rotors``, s."""
        self._rotors_before: MeasuredRotors | None = None
        """Lockstep: the measurement stamped before ``_rotors``."""
        self.rotor_measurements_used = 0
        self.state_age = LatencyStats()
        self.stamp_age = StampAge()
        """Real time: ages from the vehicle's stamps, the link's delay included."""
        self.handler: GcsHandler = (handler_factory or BasicGcsHandler)(self)

    # ------------------------------------------------------------------ DaemonPort
    @property
    def gcs(self) -> GcsLink | None:
        """The GCS link (or None)."""
        return self._gcs

    @property
    def flight_time_s(self) -> float | None:
        """Flight time of the latest tick, s."""
        return self.flight_time_s_value

    @property
    def latest_state(self) -> FloatArray | None:
        """The latest complete state."""
        return None if self.latest is None else self.latest.state

    def request_arm(self, arm: bool) -> None:
        """Arm or disarm; retried every second until the vehicle agrees.

        An arm request is the operator taking responsibility again: it clears the latched
        faults (persistent fallback, overruns, controller errors).
        """
        self.want_armed = arm
        self._next_arm_s = 0.0
        self._arm_answered = False
        if arm:
            self._report(self.safety.clear_latched(self.clock()), self.clock())
        # ``armed`` stays what the vehicle reports: a disarm the vehicle refuses (in flight)
        # must not stop the commands, or its command-loss failsafe would take over.

    def status_text(self, severity: int, text: str) -> None:
        """STATUSTEXT to ground stations and a log line."""
        _LOG.info("statustext", extra={"fields": {"severity": severity, "text": text}})
        if self._gcs is not None:
            self._gcs.send_statustext(severity, text)

    # ------------------------------------------------------------------ the loop
    def run(
        self,
        should_stop: Callable[[], bool],
        max_flight_s: float | None = None,
        max_wall_s: float | None = None,
    ) -> RunSummary:
        """Run until ``should_stop()`` or the flight / wall time limits (s)."""
        self._start_s = self.clock()
        _LOG.info(
            "starting",
            extra={
                "fields": {
                    "clock": self.config.daemon.clock,
                    "vehicle": self.config.link.vehicle_url,
                    "vehicle_port": self.vehicle.endpoint.local_port,
                    "gcs_port": None if self._gcs is None else self._gcs.endpoint.local_port,
                }
            },
        )
        self.notifier.status("waiting for the vehicle")
        # Everything built so far lives for the whole run: keep it out of the collector's
        # way so that a full collection cannot stall a tick.
        gc.collect()
        gc.freeze()
        fds = [self.vehicle.fileno()]
        if self._gcs is not None:
            fds.append(self._gcs.fileno())
        if self.wakeup_fd is not None:
            fds.append(self.wakeup_fd)
        vehicle_fd = self.vehicle.fileno()
        gcs_fd = self._gcs.fileno() if self._gcs is not None else -1
        while not should_stop():
            now = self.clock()
            if max_wall_s is not None and now - self._start_s >= max_wall_s:
                break
            if (
                max_flight_s is not None
                and self.flight_time_s_value is not None
                and self.flight_time_s_value >= max_flight_s
            ):
                break
            readable, _, _ = select.select(fds, [], [], self._timeout(now))
            now = self.clock()
            fresh: CompleteState | None = None
            if vehicle_fd in readable:
                fresh = self._on_vehicle(now)
            if self.lockstep:
                self._lockstep_step(now, fresh)
            elif self.limiter is not None and self.limiter.due(now):
                late_s = self.limiter.start_tick(now)
                self._tick(now, self.latest, overran=late_s > self.period_s)
            self._check_staleness(now)
            if self._to_relay:
                if self._gcs is not None:
                    for raw in self._to_relay:
                        self._gcs.relay(raw)
                self._to_relay.clear()
            if gcs_fd in readable and self._gcs is not None:
                for msg in self._gcs.receive():
                    self.handler.on_gcs_message(msg, now)
            self._housekeeping(now)
            if self.wakeup_fd is not None and self.wakeup_fd in readable:
                break
        return self._finish()

    def _timeout(self, now: float) -> float:
        deadlines = [self._next_heartbeat_s, now + 0.5]
        if self.limiter is not None:
            deadlines.append(self.limiter.next_tick_s)
        if self.latest is not None and self.safety.verdict is Verdict.COMMAND:
            deadlines.append(self.latest.received_s + self.safety.stale_after_s + 1e-4)
        if self.lockstep and self.safety.verdict is Verdict.HANDOVER:
            deadlines.append(now + self.period_s)
        if self.want_armed != self.armed and self.link_up:
            deadlines.append(self._next_arm_s)
        return max(0.0, min(deadlines) - now)

    def _lockstep_step(self, now: float, fresh: CompleteState | None) -> None:
        if fresh is None:
            return
        if (
            fresh.time_boot_ms == self._answered_stamp_ms
            and self._last_command is not None
            and self.commanding
        ):
            # The emulator re-sent a state we answered: our command was lost, send it again.
            stamp_us, controls = self._last_command
            self.vehicle.send_actuator_controls(stamp_us, self._group, controls)
            self.resent_commands += 1
            return
        self._tick(now, fresh, overran=False)

    def _check_staleness(self, now: float) -> None:
        """Between ticks: report a vehicle whose state stopped coming (and keep pinging)."""
        latest = self.latest
        if latest is None or self.safety.verdict is Verdict.WAITING:
            return
        if now - latest.received_s > self.safety.stale_after_s:
            self._watchdog_check(now)

    def _on_vehicle(self, now: float) -> CompleteState | None:
        fresh: CompleteState | None = None
        rejected = self.vehicle.rejected
        for raw, value, arrival_ns, read_ns in self.vehicle.receive():
            self._to_relay.append(raw)
            if isinstance(value, StampedAttitude | StampedPosition):
                last = self.assembler.last_stamp_ms
                if last is not None and value.time_boot_ms < last - VEHICLE_RESTART_MS:
                    self._on_vehicle_restart(now, last, value.time_boot_ms)
                if last is not None and last - VEHICLE_RESTART_MS <= value.time_boot_ms < last:
                    continue  # old, reordered
                if not self.lockstep:
                    self.stamp_age.observe(value.time_boot_ms * 1e-3, now)
                state = self.assembler.add(value, arrival_ns, now, read_ns)
                if state is not None:
                    fresh = state
                    self.latest = state
            elif isinstance(value, MeasuredRotors):
                self._on_rotors(now, value)
            elif isinstance(value, Heartbeat):
                self._on_heartbeat(now, value)
            elif isinstance(value, CommandAck):
                self._on_ack(now, value)
            elif isinstance(value, StatusText):
                _LOG.info(
                    "vehicle statustext",
                    extra={"fields": {"severity": value.severity, "text": value.text}},
                )
        if self.vehicle.rejected != rejected and now >= self._next_rejection_log_s:
            self._next_rejection_log_s = now + 1.0  # at most one line a second
            _LOG.warning(
                "rejected vehicle message",
                extra={
                    "fields": {
                        "reason": self.vehicle.last_rejection,
                        "rejected_total": self.vehicle.rejected,
                    }
                },
            )
        return fresh

    def _on_rotors(self, now: float, rotors: MeasuredRotors) -> None:
        latest = self._rotors
        if latest is not None and rotors.time_usec < latest.time_usec:
            return  # old, reordered
        if latest is not None and rotors.time_usec > latest.time_usec:
            self._rotors_before = latest
        self._rotors, self._rotors_s = rotors, now

    def _measured_rotors(
        self, now: float, current: CompleteState, age_s: float
    ) -> tuple[FloatArray | None, float]:
        """The rotor speeds to hand the controller with ``current`` and their age, s."""
        if not self._use_rotors:
            return None, 0.0
        fresh_s = ROTOR_FRESH_PERIODS * self.period_s
        if not self.lockstep:
            rotors = self._rotors
            if rotors is None:
                return None, 0.0
            rotor_age_s = self.stamp_age.age_s(rotors.time_usec * 1e-6, now, self._rotors_s)
            if rotor_age_s >= fresh_s:
                return None, 0.0
            return np.array(rotors.rad_s), rotor_age_s
        state_us = current.time_boot_ms * 1000
        for rotors in (self._rotors, self._rotors_before):
            if rotors is not None and rotors.time_usec < state_us:
                behind_s = (state_us - rotors.time_usec) * 1e-6
                if behind_s >= fresh_s:
                    break
                return np.array(rotors.rad_s), age_s + behind_s
        return None, 0.0

    def _on_vehicle_restart(self, now: float, last_ms: int, new_ms: int) -> None:
        self._rotors = self._rotors_before = None
        self.stamp_age.reset()
        self.assembler.reset()
        if self.flight_time_s_value is not None:
            self._time_offset_s = self.flight_time_s_value
        self._origin_ms = None
        self._answered_stamp_ms = None
        self._last_command = None
        self.safety.counters["vehicle_restarts"] += 1
        self.status_text(Severity.NOTICE, f"vehicle restarted (t {last_ms}>{new_ms} ms)")

    def _on_heartbeat(self, now: float, beat: Heartbeat) -> None:
        if beat.autopilot not in self.config.link.motor_command_autopilots:
            # PX4 or ArduPilot would read our per-motor controls as something else
            # (SET_ACTUATOR_CONTROL_TARGET group 0 is their attitude/thrust group): never
            # arm or command such a vehicle.
            if beat.autopilot not in self._refused_autopilots:
                self._refused_autopilots.add(beat.autopilot)
                self.safety.counters["vehicle_autopilot_refused"] += 1
                _LOG.error(
                    "vehicle autopilot does not take per-motor commands; not commanding it",
                    extra={"fields": {"autopilot": beat.autopilot}},
                )
                self.status_text(
                    Severity.CRITICAL,
                    f"autopilot {beat.autopilot} takes no motor commands: not flying it",
                )
            return
        previous = self.heartbeat
        if previous is not None and previous.system_status != beat.system_status:
            # e.g. the vehicle's own failsafe engaged (it then refuses our commands)
            self.safety.counters[f"vehicle_status_{beat.system_status}"] += 1
            _LOG.warning(
                "vehicle status",
                extra={"fields": {"from": previous.system_status, "to": beat.system_status}},
            )
        self.heartbeat = beat
        self.heartbeat_s = now
        if not self.link_up:
            self.link_up = True
            self._stream_tries = 0
            self._streams_acked = False
            self._next_stream_s = now
            self._next_arm_s = now
            if not self.lockstep and self.limiter is None:
                self.limiter = RateLimiter(self.period_s, now)
            _LOG.info(
                "vehicle link up",
                extra={"fields": {"type": beat.mav_type, "armed": beat.armed}},
            )
            self.notifier.ready("vehicle link up")
        ack_recent = self._ack_armed_s is not None and now - self._ack_armed_s < ACK_TRUST_S
        if beat.armed != self.armed and not (ack_recent and not beat.armed):
            self.armed = beat.armed
            _LOG.info("vehicle armed" if beat.armed else "vehicle disarmed")
            if not beat.armed and self.want_armed:
                self._next_arm_s = now

    def _on_ack(self, now: float, ack: CommandAck) -> None:
        _LOG.info("command ack", extra={"fields": {"command": ack.command, "result": ack.result}})
        refused = ack.result != MAV_RESULT_ACCEPTED
        if ack.command == MAV_CMD_COMPONENT_ARM_DISARM:
            self._arm_answered = True
        if ack.command == MAV_CMD_COMPONENT_ARM_DISARM and refused and not self.want_armed:
            # A disarm the vehicle refuses (in flight): stay armed and keep flying it. A
            # refused arm is retried every ARM_RETRY_S as before.
            self.want_armed = self.armed
            self.status_text(Severity.WARNING, "vehicle refused to disarm")
        elif ack.command == MAV_CMD_COMPONENT_ARM_DISARM and not refused:
            self.armed = self.want_armed
            self._ack_armed_s = now if self.armed else None
            # Lockstep: the emulator re-sends the state it waits on (every 0.25 s); the
            # first commanded tick answers that, with a fresh arrival time.
        elif ack.command == MAV_CMD_SET_MESSAGE_INTERVAL and ack.result == MAV_RESULT_ACCEPTED:
            self._streams_acked = True

    def _housekeeping(self, now: float) -> None:
        if now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + HEARTBEAT_PERIOD_S
            status = self._system_status()
            self.vehicle.send_heartbeat(status)
            if self._gcs is not None:
                self._gcs.send_heartbeat(status)
            self.handler.on_idle(now)
        if not self.commanding:
            self.notifier.watchdog(now)  # rate-limited; the tick pings while flying
        if not self.link_up:
            return
        if (
            not self._streams_acked
            and self._stream_tries < STREAM_REQUEST_TRIES
            and now >= self._next_stream_s
        ):
            rate = self.config.daemon.stream_rate_hz
            self.vehicle.request_message_interval(MSG_ID_ATTITUDE, rate)
            self.vehicle.request_message_interval(MSG_ID_LOCAL_POSITION_NED, rate)
            if self._use_rotors:  # measured rotor speeds as fresh as the state
                self.vehicle.request_message_interval(MSG_ID_ESC_STATUS, rate)
            self._stream_tries += 1
            self._next_stream_s = now + ARM_RETRY_S
        if self.want_armed != self.armed and now >= self._next_arm_s:
            self.vehicle.send_arm(self.want_armed)
            self._next_arm_s = now + (ARM_RETRY_S if self._arm_answered else ARM_UNANSWERED_RETRY_S)
            _LOG.info("arming" if self.want_armed else "disarming")

    def _system_status(self) -> int:
        if not self.link_up:
            return int(MAV_STATE_BOOT)
        if self.safety.verdict is Verdict.HANDOVER:
            return int(MAV_STATE_CRITICAL)
        if self.commanding:
            return int(MAV_STATE_ACTIVE)
        return int(MAV_STATE_STANDBY)

    # ------------------------------------------------------------------ ticks
    def _assess(self, now: float, current: CompleteState | None) -> Assessment:
        """The safety verdict; WAITING while the link is down or the vehicle disarmed."""
        if not self.link_up:
            return self.safety.standby(now, "no vehicle heartbeat yet")
        if not self.armed:
            return self.safety.standby(now, "vehicle disarmed")
        return self.safety.assess(
            now,
            None if current is None else current.state,
            None if current is None else current.received_s,
            self.heartbeat_s,
        )

    def _watchdog_check(self, now: float) -> None:
        assessment = self._assess(now, self.latest)
        if assessment.verdict is not Verdict.COMMAND:
            self.commanding = False
        self.notifier.watchdog(now)
        self._report(assessment.events, now)

    def _tick(self, now: float, current: CompleteState | None, overran: bool) -> None:
        """One control tick on ``current`` (the state to answer)."""
        tick_ns = time.time_ns()
        self.ticks += 1
        assessment = self._assess(now, current)
        events = list(assessment.events)
        result: ControlResult | None = None
        source = self.static_reference
        latency_ns = 0
        t_s = math.nan
        age_s = 0.0
        if current is not None and assessment.verdict is Verdict.COMMAND:
            if self._origin_ms is None:
                self._origin_ms = current.time_boot_ms
            t_s = self._time_offset_s + (current.time_boot_ms - self._origin_ms) / 1000.0
            tick_time_s = t_s if self.lockstep else now
            age_s = (
                0.0
                if self.lockstep
                else self.stamp_age.age_s(current.time_boot_ms * 1e-3, now, current.received_s)
            )
            if not self.commanding:
                u0 = self._u_last if self._u_last is not None else self._u_hover
                self.controller.reset(current.state, u0, tick_time_s, age_s)
            self.flight_time_s_value = t_s
            view = TickView(t_s, now, current.state, True, self.armed)
            source = self.handler.on_tick(view) or self.static_reference
            try:
                lead_s = self.controller.lead_s(age_s)
                pv = source.preview(t_s + lead_s, self.period_s, self.controller.horizon)
                rotor_rad_s, rotor_age_s = self._measured_rotors(now, current, age_s)
                result = self.controller.step(
                    current.state, pv, age_s, tick_time_s, rotor_rad_s, rotor_age_s
                )
                if rotor_rad_s is not None:
                    self.rotor_measurements_used += 1
                if not self.lockstep:
                    self.state_age.add_ns(round(age_s * 1e9))
            except ControlInputError as err:
                events.extend(self.safety.record_controller_error(now, str(err)))
                result = None
            if result is not None:
                controls = encode_controls(
                    result.u.tolist(), self._mode, self._channels, self._motor_max
                )
                stamp_us = current.time_boot_ms * 1000
                self.vehicle.send_actuator_controls(stamp_us, self._group, controls)
                sent_ns = time.time_ns()
                latency_ns = sent_ns - current.arrival_ns
                self._answered_stamp_ms = current.time_boot_ms
                self._last_command = (stamp_us, controls)
                self._u_last = result.u
                self.commanding = True
                self.commanded_ticks += 1
                if self._first_command_s is None:
                    self._first_command_s = now
                if self.lockstep:
                    self.latency.add_ns(latency_ns)
                    self.processing.add_ns(sent_ns - current.read_ns)
                else:
                    self.processing.add_ns(sent_ns - tick_ns)
                events.extend(
                    self.safety.record_control(now, result.status, overran, result.reason)
                )
            else:
                self.commanding = False
        else:
            self.commanding = False
        self.notifier.watchdog(now)
        if current is None:
            self._report(tuple(events), now)
            return
        if result is not None and self._gcs is not None and self.ticks % self._decimation == 0:
            self._gcs.send_solver_telemetry(
                current.time_boot_ms * 1000,
                result.solve_time_s * 1e3,
                result.slack,
                STATUS_CODES[result.status],
            )
        if self.flight_log is not None:
            ref_t = t_s if not math.isnan(t_s) else (self.flight_time_s_value or 0.0)
            ref_row = source.reference_at(ref_t)
            self.flight_log.write(
                t_s=ref_t,
                stamp_ms=current.time_boot_ms,
                monotonic_s=now,
                verdict=assessment.verdict.value,
                status=result.status.value if result is not None else "none",
                state=current.state,
                reference=ref_row,
                u_rad_s=None if result is None else result.u,
                solve_time_s=0.0 if result is None else result.solve_time_s,
                slack=0.0 if result is None else result.slack,
                iterations=0 if result is None else result.iterations,
                latency_us=latency_ns / 1e3 if latency_ns else (now - current.received_s) * 1e6,
                state_age_s=age_s,
            )
        self._report(tuple(events), now)

    def _report(self, events: tuple[SafetyEvent, ...], now: float) -> None:
        for event in events:
            self.events.append(event)
            state_age = None if self.latest is None else now - self.latest.received_s
            # As loud in the log as on the GCS: a healthy start (waiting -> command) is info.
            level = logging.WARNING if event.severity <= Severity.WARNING else logging.INFO
            _LOG.log(
                level,
                "transition",
                extra={
                    "fields": {
                        "kind": event.kind,
                        "from": event.previous,
                        "to": event.current,
                        "reason": event.reason,
                        "monotonic_s": now,
                        "state_age_s": state_age,
                        "flight_time_s": self.flight_time_s_value,
                    }
                },
            )
            if self._gcs is not None:
                self._gcs.send_statustext(int(event.severity), event.text)
            if event.kind == "verdict":
                self.notifier.status(f"{event.current}: {event.reason}")

    def close(self) -> None:
        """Close the flight log, the links and the notify socket."""
        if self.flight_log is not None:
            self.flight_log.close()
        self.vehicle.endpoint.close()
        if self._gcs is not None:
            self._gcs.endpoint.close()
        self.notifier.close()

    def _finish(self) -> RunSummary:
        self.notifier.stopping()
        summary = RunSummary(clock=self.config.daemon.clock)
        summary.ticks = self.ticks
        summary.commanded_ticks = self.commanded_ticks
        summary.flight_time_s = self.flight_time_s_value or 0.0
        end_s = self.clock()
        summary.wall_time_s = end_s - self._start_s
        if self._first_command_s is not None:
            summary.flying_wall_s = end_s - self._first_command_s
            if summary.flying_wall_s > 0:
                summary.real_time_factor = summary.flight_time_s / summary.flying_wall_s
        summary.resent_commands = self.resent_commands
        lat = self.latency.report()
        summary.latency_p50_ms, summary.latency_p99_ms = lat.p50_ms, lat.p99_ms
        summary.latency_max_ms = lat.max_ms
        proc = self.processing.report()
        summary.processing_p50_ms, summary.processing_p99_ms = proc.p50_ms, proc.p99_ms
        age = self.state_age.report()
        summary.state_age_p50_ms, summary.state_age_p99_ms = age.p50_ms, age.p99_ms
        summary.rotor_measurements_used = self.rotor_measurements_used
        if self.limiter is not None:
            timing = self.limiter.report()
            summary.jitter_p50_ms, summary.jitter_p99_ms = (
                timing.jitter_p50_ms,
                timing.jitter_p99_ms,
            )
            summary.jitter_max_ms = timing.jitter_max_ms
            summary.overruns = timing.overruns
        summary.rx_rejected = self.vehicle.rejected
        summary.rx_bad = self.vehicle.endpoint.counters.rx_bad
        summary.counters = dict(self.safety.counters)
        if self.flight_log is not None:
            summary.log_path = str(self.flight_log.path)
        return summary


__all__ = ["Daemon", "RunSummary"]
