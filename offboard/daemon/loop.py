"""The daemon loop: vehicle link + safety + controller + reference, at the control period.

One thread and one ``select`` over the vehicle link, the GCS link and a wake-up descriptor
(signals); nothing busy-waits. Two clocks:

* ``realtime``: a :class:`~offboard.daemon.timing.RateLimiter` ticks every Ts on ``time.monotonic``
  with the latest complete state (ATTITUDE + LOCAL_POSITION_NED with the same stamp);
* ``lockstep``: one tick per new complete state, answered at once with the command stamped
  with that state's time; a state re-sent with an already answered stamp gets the same
  command again (the emulator re-sends when a command was lost).

Every tick: the vehicle session (:mod:`offboard.core.session`, pure) says what to send -
nothing, idle or hover (a command stream before and through arming), or the controller's
command on the session's, the mission's or the configured reference, each through the
output encoder of the vehicle's autopilot (:mod:`offboard.daemon.vehicle_profile`: per-motor
controls, or body rates and thrust for PX4 and ArduPilot); when it
commands, the safety monitor decides (command / hand over); the controller steps, the command
goes out, then - off the latency path - the systemd watchdog ping, solver telemetry, the CSV
row and any transition's STATUSTEXT. The session's actions (vehicle commands, answers to a
GCS, texts, mission steps) are carried out by :meth:`Daemon._act`.
In real time the state's age handed to the controller is its age from the vehicle's stamp
(:mod:`offboard.daemon.stamp_age`: the wait since arrival plus the time it spent on the link
beyond the quickest datagram), so link jitter is compensated as well as the tick's phase.

Measured rotor speeds (ESC_STATUS, typed by the vehicle link) reach the controller when its
model has rotor states; :mod:`offboard.daemon.rotors` picks the one for each tick.

Between state arrivals a staleness deadline wakes the loop, so a lost vehicle is reported
``stale_state_periods`` periods after its last state, and the watchdog ping keeps going
while the loop is healthy even with no vehicle.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import math
import os
import time
from collections import Counter, deque
from collections.abc import Callable

import numpy as np

from offboard.config import Config
from offboard.core.control.base import ControlInputError, ControlResult, ControlStatus
from offboard.core.control.flight import FlightController
from offboard.core.mission.trajectory import Pose
from offboard.core.model import FloatArray, VehicleParams, hover_trim
from offboard.core.output import MotorControls, Setpoint
from offboard.core.safety import Assessment, SafetyEvent, SafetyMonitor, Severity, Verdict
from offboard.core.session.actions import (
    Kind,
    Output,
    Request,
    Source,
    Ticket,
    TickPlan,
    Transition,
)
from offboard.core.session.autopilot import VehicleStatus
from offboard.core.session.machine import VehicleSession
from offboard.core.session.modes import SessionState
from offboard.core.session.ramps import hold_plan
from offboard.core.session.standard_modes import heartbeat_custom_mode
from offboard.core.session.transitions import COMMANDING
from offboard.core.state import CompleteState, StateAssembler
from offboard.core.vehicle_clock import Judgement, VehicleClock
from offboard.daemon.gcs_map import GcsMap
from offboard.daemon.identity import GcsIdentity
from offboard.daemon.links import GcsLink, MeasuredRotors, Refused, VehicleLink
from offboard.daemon.logs import RunLogs
from offboard.daemon.params import ParamRequest, ParamService, ParamSetup
from offboard.daemon.refusals import Refusals
from offboard.daemon.rotors import RotorTracker
from offboard.daemon.seams import (
    BasicGcsHandler,
    GcsHandler,
    GcsHandlerFactory,
    ReferenceSource,
    ShiftedReference,
    StaticReference,
    TickView,
    reference_from_config,
)
from offboard.daemon.session_driver import SessionDriver
from offboard.daemon.signing import DaemonSigning
from offboard.daemon.stamp_age import StampAge
from offboard.daemon.summary import RunSummary
from offboard.daemon.timing import LatencyStats, RateLimiter
from offboard.daemon.vehicle_profile import VehicleProfile
from offboard.io.flightlog import FlightLog
from offboard.io.notify import Notifier
from offboard.io.waiting import wait_readable
from offboard.mavlink.messages import (
    CommandAck,
    Heartbeat,
    ParamValue,
    RawFrame,
    StampedAttitude,
    StampedPosition,
    StatusText,
)
from offboard.mavlink.messages.enums import (
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_RESULT_ACCEPTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_BOOT,
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
    MAV_STATE_STANDBY,
    MSG_ID_ATTITUDE,
    MSG_ID_ESC_STATUS,
    MSG_ID_LOCAL_POSITION_NED,
    command_name,
    command_result_name,
    mav_type_name,
    severity_name,
    system_status_name,
)

_LOG = logging.getLogger("offboard.daemon.loop")

HEARTBEAT_PERIOD_S = 1.0
STREAM_REQUEST_TRIES = 3
STREAM_RETRY_S = 1.0
WAITING_REPORT_S = 3.0
"""While no vehicle is heard, a 'waiting for the vehicle' line goes out this often, s."""
STOP_LIMIT_S = 2.0
"""A stop (SIGTERM, SIGINT) ends the run after at most this long, s."""
PROGRESS_PERIOD_S = 1.0
"""Mission progress (NAMED_VALUE_FLOAT wp_dist, wp_eta) goes to the GCS this often, s."""
GREET_PERIOD_S = 0.2
"""A new ground station is greeted (the file faults, the latest STATUSTEXT) at most this
often, s; one that connects meanwhile is greeted when the period is over."""

EVENTS_KEPT = 1000
"""Latest transitions kept in memory (all of them are logged and counted)."""
STATUS_CODES = {s: i for i, s in enumerate(ControlStatus)}
"""Ladder rung as a number for telemetry (DEBUG_VECT z): optimal 0 .. direct 4."""

_SYSTEM_STATUS = {
    SessionState.DISCONNECTED: MAV_STATE_BOOT,
    SessionState.STANDBY: MAV_STATE_STANDBY,
    SessionState.ARMING: MAV_STATE_STANDBY,
    SessionState.LANDED: MAV_STATE_ACTIVE,
    SessionState.HANDOVER: MAV_STATE_CRITICAL,
    SessionState.VEHICLE_FAILSAFE: MAV_STATE_CRITICAL,
    SessionState.CRASHED: MAV_STATE_EMERGENCY,
}
"""Our HEARTBEAT's MAV_STATE in each session state (ACTIVE when commanding)."""


def collect_ahead() -> None:
    """After a command went out: run the collection the allocator would soon run by itself
    (generation 0 once half its threshold is allocated; 1 and 2 as often as the collector's
    own thresholds ask), so that it does not fall inside the next tick's latency (a young
    collection costs about 0.2 ms on a slow host)."""
    young, middle, old = gc.get_count()
    young_limit, middle_limit, old_limit = gc.get_threshold()
    if young_limit <= 0 or young < young_limit // 2:
        return  # (the collector off, or not due for a while)
    generation = 0
    if middle >= middle_limit:
        generation = 2 if old >= old_limit else 1
    gc.collect(generation)


def _same_source(a: ReferenceSource, b: ReferenceSource) -> bool:
    """Whether two pure references are the same time function (the configured one shifted
    to the same start, or the same session plan)."""
    if a is b:
        return True
    return (
        isinstance(a, ShiftedReference)
        and isinstance(b, ShiftedReference)
        and a.source is b.source
        and a.start_s == b.start_s
    )


class Daemon:
    """The offboard control loop.

    Args:
        config: the whole configuration.
        vehicle: the vehicle link (opened).
        gcs: the GCS link, or None.
        controller: the control law behind its delay compensation (``make_flight_controller``);
            the tick hands it the state's age (0 in lockstep) and the tick time (session
            clock in lockstep, the monotonic clock in real time).
        notifier: the systemd notifier (a no-op one without NOTIFY_SOCKET).
        flight_log: the CSV log, or None.
        handler_factory: builds the GCS handler (default :class:`BasicGcsHandler`).
        clock: monotonic seconds.
        wakeup_fd: a descriptor made readable to wake the loop (signal wake-up), or None;
            what is written to it is drained.
        param_setup: the parameter service's setup (:mod:`offboard.daemon.params`); None: the
            parameter protocol is not answered.
        logs: the run's logs and file faults (:mod:`offboard.daemon.logs`), or None: their
            notices go to ground stations off the tick, and to each one that connects.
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
        param_setup: ParamSetup | None = None,
        logs: RunLogs | None = None,
        signing: DaemonSigning | None = None,
    ) -> None:
        self.config = config
        self.logs = logs
        self.signing = signing or DaemonSigning()
        """Both links' MAVLink 2 signing (offboard/daemon/signing.py; default: off)."""
        self.vehicle = vehicle
        self._gcs = gcs
        self.controller = controller
        self.notifier = notifier
        self.flight_log = flight_log
        self.clock = clock
        self.wakeup_fd = wakeup_fd
        self.period_s = config.mpc.period_s
        self.lockstep = config.daemon.clock == "lockstep"
        self._busy_poll_s = config.daemon.busy_poll_s
        self.safety = SafetyMonitor(config.safety, self.period_s, config.link.heartbeat_timeout_s)
        self.static_reference = StaticReference(reference_from_config(config.reference))
        # where the configured reference starts: just before t = 0 (a step at 0 is its point)
        start_row = self.static_reference.reference_at(-1e-6)
        self.session = VehicleSession(
            config.session,
            config.link.heartbeat_timeout_s,
            auto_arm=config.daemon.arm_on_start,
            brake_accel_m_s2=config.mission.horizontal_accel_m_s2,
            configured_start=Pose(
                (float(start_row[0]), float(start_row[1]), float(start_row[2])),
                float(start_row[5]),
            ),
            max_altitude_m=config.safety.max_altitude_m,
            hover_throttle=config.autopilot.hover_throttle,
        )
        params = VehicleParams.from_config(config.vehicle)
        self._u_hover = hover_trim(params, config.mpc.hover_altitude_m)[1]
        self._hover_thrust = float(np.sum(np.square(self._u_hover)))
        self._motor_max = params.motor_max_rad_s
        self._channels = config.daemon.motor_channels
        self._idle_rad_s = np.zeros(4)
        self.counters: Counter[str] = Counter()
        """The daemon's own counts (session transitions, arms, vehicle restarts); the summary
        shows them beside the safety monitor's."""
        self.profile = VehicleProfile(
            config, vehicle, self.session, self.status_text, self.counters
        )
        """The vehicle's autopilot adapter, output encoder and parameters."""
        self.latency = LatencyStats()
        self.processing = LatencyStats()
        self.limiter: RateLimiter | None = None
        skew_ms = 0 if self.lockstep else round(self.period_s * 1000 / 2)
        self.assembler = StateAssembler(skew_ms)
        self.vehicle_clock = VehicleClock()
        """Which state stamps to believe; a restart only when the vehicle confirms it."""
        self.latest: CompleteState | None = None
        self.heartbeat: Heartbeat | None = None
        self.heartbeat_s: float | None = None
        self._next_heartbeat_s = 0.0
        self._stream_tries = 0
        self._next_stream_s = 0.0
        self._streams_acked = False
        self.commanding = False
        """The last tick sent the controller's command."""
        self._answered_stamp_ms: int | None = None
        self._last_command: tuple[int, Setpoint] | None = None
        self._u_last: FloatArray | None = None
        self._u_last_thrust_fraction = 0.0
        """The last command's collective thrust over the hover thrust."""
        self._origin_ms: int | None = None
        self._time_offset_s = 0.0
        self.session_time_s: float | None = None
        """Session clock of the latest state: the vehicle's time since the first one, s."""
        self._first_command_t_s: float | None = None
        self.flight_time_s_value: float | None = None
        """Session clock since the first commanded tick, s."""
        self.ticks = 0
        self.commanded_ticks = 0
        self._start_s = clock()
        self._decimation = config.daemon.telemetry_decimation
        self.events: deque[SafetyEvent] = deque(maxlen=EVENTS_KEPT)
        self.transitions: deque[Transition] = deque(maxlen=EVENTS_KEPT)
        self.resent_commands = 0
        self._first_command_s: float | None = None
        self._next_rejection_log_s = 0.0
        self._to_relay: list[RawFrame] = []
        self._awaited_half = False
        """The last loop went back to ``select`` for the other half of a state."""
        self.vehicle.measure_rotors(self._channels, self._motor_max)
        self._use_rotors = controller.compensator.rotor_states
        self.state_age = LatencyStats()
        self.stamp_age = StampAge()
        """Real time: ages from the vehicle's stamps, the link's delay included."""
        self.rotors = RotorTracker(self.period_s, self.lockstep, self.stamp_age)
        self._sources: dict[int, StaticReference] = {}
        self._prepared: tuple[ReferenceSource, float, FloatArray] | None = None
        """Lockstep: the next tick's preview, computed after the last send (source, from
        which session time, the rows)."""
        self._last_text: StatusText | None = None
        self._greeted: set[tuple[str, int]] = set()
        self._greet_due = False
        self._next_greet_s = 0.0
        self._next_waiting_s = self._start_s + WAITING_REPORT_S
        self._next_progress_s = 0.0
        self._stop_limit_s = math.inf
        self.vehicle_seen = False
        self.driver = SessionDriver(self)
        self.handler: GcsHandler = (handler_factory or BasicGcsHandler)(self)
        self.params = ParamService(self, param_setup, clock) if param_setup is not None else None
        """The parameter protocol on the GCS link (None: not answered)."""
        self.gcs_map = GcsMap(self, clock)
        """The vehicle on the GCS's map and the session's modes (offboard/daemon/gcs_map.py)."""
        self.identity: GcsIdentity | None = None
        """Answers AUTOPILOT_VERSION, PROTOCOL_VERSION and stream-rate requests."""
        self.refusals: Refusals | None = None
        """Answers the GCS writes the authorisation policy refused."""
        if gcs is not None:
            self.identity = GcsIdentity(config, gcs, lambda: self.profile.mode == "attitude_rate")
            unchanged = self.params.unchanged if self.params is not None else None
            self.refusals = Refusals(config.link, gcs, unchanged)

    # ------------------------------------------------------------------ DaemonPort
    @property
    def gcs(self) -> GcsLink | None:
        """The GCS link (or None)."""
        return self._gcs

    @property
    def flight_time_s(self) -> float | None:
        """Session clock of the latest state while the daemon flies the vehicle, s (None
        otherwise: mission commands are then refused as 'not flying')."""
        return self.session_time_s if self.session.state in COMMANDING else None

    @property
    def latest_state(self) -> FloatArray | None:
        """The latest complete state."""
        return None if self.latest is None else self.latest.state

    @property
    def throttle(self) -> float | None:
        """The last command's thrust as a fraction of the motors' maximum (None: none)."""
        if self._u_last is None or not self.commanding:
            return None
        return float(np.sum(np.square(self._u_last)) / np.sum(np.square(self._motor_max)))

    @property
    def rung(self) -> ControlStatus:
        """The ladder rung of the last commanded tick."""
        return self.safety.rung

    @property
    def stale_after_s(self) -> float:
        """A state older than this is stale, s."""
        return self.safety.stale_after_s

    @property
    def armed(self) -> bool:
        """Whether the vehicle is armed (as the session knows it)."""
        return self.session.armed

    def request_arm(self, arm: bool) -> None:
        """Arm or disarm as an operator request with nobody waiting for the answer."""
        now = self.clock()
        kind = Kind.ARM if arm else Kind.DISARM
        state = self.fresh_state(now)
        request = Request(kind, Ticket(0, None))
        self.driver.act(self.session.request(now, self.session_time_s, request, state), now)

    def mission_landed(self) -> None:
        """The mission's land item touched down: the session lands from where it is."""
        t_s, state = self.session_time_s, self.latest_state
        if t_s is not None and state is not None:
            now = self.clock()
            self.driver.act(self.session.mission_landed(now, t_s, state), now)

    def status_text(self, severity: int, text: str) -> None:
        """STATUSTEXT to ground stations and a log line."""
        level = logging.WARNING if severity <= Severity.WARNING else logging.INFO
        fields = {"severity": severity_name(severity), "text": text}
        _LOG.log(level, "statustext", extra={"fields": fields})
        self._last_text = StatusText(severity, text)
        if self._gcs is not None:
            self._gcs.send_statustext(severity, text)

    # ------------------------------------------------------------------ the loop
    def run(
        self,
        should_stop: Callable[[], bool],
        max_flight_s: float | None = None,
        max_wall_s: float | None = None,
        vehicle_timeout_s: float | None = None,
    ) -> RunSummary:
        """Run until ``should_stop()`` (then the stop action), the flight / wall time limits
        (s), or no vehicle heard for ``vehicle_timeout_s`` since the start (s)."""
        self._start_s = self.clock()
        self._next_waiting_s = self._start_s + WAITING_REPORT_S
        _LOG.info(
            "starting",
            extra={
                "fields": {
                    "clock": self.config.daemon.clock,
                    "vehicle": self.config.link.vehicle_url,
                    "vehicle_port": self.vehicle.endpoint.local_port,
                    "gcs_port": None if self._gcs is None else self._gcs.endpoint.local_port,
                    "arm_on_start": self.config.daemon.arm_on_start,
                }
            },
        )
        self.notifier.status("waiting for the vehicle")
        # Everything built so far lives for the whole run: keep it out of the collector's
        # way so that a full collection cannot stall a tick.
        gc.collect()
        gc.freeze()
        reason = "stopped"
        while True:
            # Asked every iteration: a stream endpoint's descriptor changes when it reconnects
            # (while down it is its retry timer, readable when the next attempt is due).
            vehicle_fd = self.vehicle.fileno()
            gcs_fd = self._gcs.fileno() if self._gcs is not None else -1
            fds = [fd for fd in (vehicle_fd, gcs_fd, self.wakeup_fd) if fd is not None and fd >= 0]
            now = self.clock()
            if should_stop() and not self.session.stopping:
                self.driver.act(self.session.begin_stop(now), now)
                self._stop_limit_s = now + STOP_LIMIT_S
            if self.session.stopped or now >= self._stop_limit_s:
                break
            if max_wall_s is not None and now - self._start_s >= max_wall_s:
                reason = "limit"
                break
            if (
                max_flight_s is not None
                and self.flight_time_s_value is not None
                and self.flight_time_s_value >= max_flight_s
            ):
                reason = "limit"
                break
            if (
                vehicle_timeout_s is not None
                and not self.vehicle_seen
                and now - self._start_s >= vehicle_timeout_s
            ):
                _LOG.error(
                    "no vehicle",
                    extra={
                        "fields": {
                            "url": self.config.link.vehicle_url,
                            "after_s": vehicle_timeout_s,
                        }
                    },
                )
                reason = "no_vehicle"
                break
            readable = wait_readable(fds, self._timeout(now), self._busy_poll_s)
            now = self.clock()
            fresh: CompleteState | None = None
            if vehicle_fd in readable:
                fresh = self._on_vehicle(now)
                if self._await_other_half(fresh):
                    continue  # (its datagram is on its way: read it before anything else)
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
                    if isinstance(msg, Refused):  # the authorisation policy said no
                        if self.refusals is not None:
                            self.refusals.refuse(msg, now)
                        continue
                    if isinstance(msg, ParamRequest):
                        if self.params is not None:
                            self.params.on_message(msg, now)
                        continue
                    if self.gcs_map.on_gcs(msg):  # (REQUEST_MESSAGE of a map message)
                        continue
                    if self.identity is None or not self.identity.handle(msg):
                        self.driver.on_gcs(msg, now)
                self._on_setup_signing()
                self._greet_new_peers(now)
            self._housekeeping(now)
            self.gcs_map.poll(now)
            if self.wakeup_fd is not None and self.wakeup_fd in readable:
                with contextlib.suppress(BlockingIOError):
                    os.read(self.wakeup_fd, 512)
        return self._finish(reason)

    def _await_other_half(self, fresh: CompleteState | None) -> bool:
        """Lockstep: whether to go back to ``select`` at once for the other half of a state
        (ATTITUDE in, LOCAL_POSITION_NED a few microseconds behind) rather than do the
        loop's other work first, which would delay its command; never twice in a row."""
        wait = self.lockstep and fresh is None and self.assembler.half and not self._awaited_half
        self._awaited_half = wait
        return wait

    def _timeout(self, now: float) -> float:
        deadlines = [self._next_heartbeat_s, now + 0.5, self._stop_limit_s, self.gcs_map.next_due_s]
        if self.limiter is not None:
            deadlines.append(self.limiter.next_tick_s)
        if self.latest is not None and self.commanding:
            deadlines.append(self.latest.received_s + self.safety.stale_after_s + 1e-4)
        if self.lockstep and self.session.state is not SessionState.DISCONNECTED:
            deadlines.append(now + self.period_s)
        if self.session.stopping:
            deadlines.append(now + 0.05)
        if self.params is not None:
            deadlines.append(self.params.deadline_s)
        if self._greet_due:
            deadlines.append(self._next_greet_s)
        return max(0.0, min(deadlines) - now)

    def _lockstep_step(self, now: float, fresh: CompleteState | None) -> None:
        if fresh is None:
            if self.latest is not None and self.session.state is not SessionState.DISCONNECTED:
                self._tick_without_state(now)
            return
        if fresh.time_boot_ms == self._answered_stamp_ms and self._last_command is not None:
            # The emulator re-sent a state we answered: our command was lost, send it again.
            stamp_ms, setpoint = self._last_command
            self._emit(stamp_ms, setpoint)
            self.resent_commands += 1
            return
        self._tick(now, fresh, overran=False)

    def _tick_without_state(self, now: float) -> None:
        """Lockstep between states: the session's timers and the vehicle's answers still run."""
        _, actions = self.session.tick(now, self.session_time_s, None)
        self.driver.act(actions, now)

    def _check_staleness(self, now: float) -> None:
        """Between ticks: report a vehicle whose state stopped coming (and keep pinging)."""
        latest = self.latest
        if latest is None or not self.commanding:
            return
        if now - latest.received_s > self.safety.stale_after_s:
            assessment = self._assess(now, latest)
            self.report(assessment.events, now)
            if assessment.verdict is Verdict.HANDOVER:
                self.commanding = False
                self.driver.act(self.session.handover(now, self._reason(assessment)), now)
            self.notifier.watchdog(now)

    # ------------------------------------------------------------------ the vehicle
    def _on_vehicle(self, now: float) -> CompleteState | None:
        fresh: CompleteState | None = None
        rejected = self.vehicle.rejected
        received = self.vehicle.receive()
        if received:
            self.session.on_vehicle_message(now)
        for raw, value, arrival_ns, read_ns in received:
            self._to_relay.append(raw)
            if isinstance(value, StampedAttitude | StampedPosition):
                judgement = self.vehicle_clock.judge(value.time_boot_ms)
                if judgement in (Judgement.REORDERED, Judgement.OUTLIER):
                    continue  # old, reordered; or a time base the vehicle did not confirm
                if judgement is not Judgement.IN_ORDER:
                    self._on_time_base(now, judgement)
                if not self.lockstep:
                    self.stamp_age.observe(value.time_boot_ms * 1e-3, now)
                state = self.assembler.add(value, arrival_ns, now, read_ns)
                if state is not None:
                    fresh = state
                    self.latest = state
            elif isinstance(value, MeasuredRotors):
                self.rotors.add(now, value)
            elif isinstance(value, Heartbeat):
                self._on_heartbeat(now, value)
            elif isinstance(value, CommandAck):
                self._on_ack(now, value)
            elif isinstance(value, ParamValue):
                self.profile.on_param(value)
            elif isinstance(value, StatusText):
                _LOG.info(
                    "vehicle statustext",
                    extra={
                        "fields": {"severity": severity_name(value.severity), "text": value.text}
                    },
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

    def _on_time_base(self, now: float, judgement: Judgement) -> None:
        """The vehicle confirmed a new time base (:mod:`offboard.core.vehicle_clock`): a
        restart, or a forward jump of its clock (the state assembly starts over)."""
        last_ms = self.vehicle_clock.previous_ms or 0
        new_ms = self.vehicle_clock.last_ms or 0
        if judgement is Judgement.RESTART:
            self._on_vehicle_restart(now, last_ms, new_ms)
            return
        self.counters["vehicle_time_jumps"] += 1
        self.stamp_age.reset()
        self.assembler.reset()
        _LOG.warning("vehicle time jump", extra={"fields": {"from_ms": last_ms, "to_ms": new_ms}})

    def _on_vehicle_restart(self, now: float, last_ms: int, new_ms: int) -> None:
        self.rotors.reset()
        self.stamp_age.reset()
        self.assembler.reset()
        if self.session_time_s is not None:
            self._time_offset_s = self.session_time_s
        self._origin_ms = None
        self._answered_stamp_ms = None
        self._last_command = None
        self._streams_acked = False  # a restarted vehicle forgot the message intervals
        self._stream_tries = 0
        self._next_stream_s = now
        self.session.on_vehicle_restart()
        self.profile.on_vehicle_restart(now)
        self.counters["vehicle_restarts"] += 1
        self.status_text(Severity.NOTICE, f"vehicle restarted (t {last_ms}>{new_ms} ms)")

    def _on_heartbeat(self, now: float, beat: Heartbeat) -> None:
        # The adapter of its autopilot (PX4, ArduPilot, the generic per-motor vehicle), or
        # nothing: an unknown autopilot, or one that takes no configured output mode, is
        # never armed or commanded.
        idle = self.session.state in (SessionState.DISCONNECTED, SessionState.STANDBY)
        if not self.profile.accept(now, beat.autopilot, idle and not self.session.armed):
            return
        previous = self.heartbeat
        if previous is not None and previous.system_status != beat.system_status:
            critical = beat.system_status >= MAV_STATE_CRITICAL
            _LOG.log(
                logging.WARNING if critical else logging.INFO,
                "vehicle status",
                extra={
                    "fields": {
                        "from": system_status_name(previous.system_status),
                        "to": system_status_name(beat.system_status),
                        "mode": self.session.autopilot.mode_name(self._status(beat)),
                    }
                },
            )
        if previous is not None and previous.armed != beat.armed:
            _LOG.info("vehicle armed" if beat.armed else "vehicle disarmed")
        self.heartbeat = beat
        self.heartbeat_s = now
        judgement = self.vehicle_clock.heartbeat()
        if judgement is not None:
            self._on_time_base(now, judgement)
        if not self.vehicle_seen or self.session.state is SessionState.DISCONNECTED:
            self.vehicle_seen = True
            self._stream_tries = 0
            self._streams_acked = False
            self._next_stream_s = now
            if not self.lockstep and self.limiter is None:
                self.limiter = RateLimiter(self.period_s, now)
            _LOG.info(
                "vehicle link up",
                extra={
                    "fields": {
                        "type": mav_type_name(beat.mav_type),
                        "armed": beat.armed,
                        "status": system_status_name(beat.system_status),
                    }
                },
            )
            self.notifier.ready("vehicle link up")
        self.driver.act(self.session.on_heartbeat(now, self._status(beat)), now)

    @staticmethod
    def _status(beat: Heartbeat) -> VehicleStatus:
        return VehicleStatus(beat.armed, beat.custom_mode, beat.system_status)

    def _on_ack(self, now: float, ack: CommandAck) -> None:
        _LOG.info(
            "vehicle command ack",
            extra={
                "fields": {
                    "command": command_name(ack.command),
                    "result": command_result_name(ack.result),
                }
            },
        )
        if ack.command == MAV_CMD_SET_MESSAGE_INTERVAL:
            self._streams_acked = self._streams_acked or ack.result == MAV_RESULT_ACCEPTED
            return
        self.driver.act(self.session.on_ack(now, ack.command, ack.result), now)

    # ------------------------------------------------------------------ ground stations
    def _greet_new_peers(self, now: float) -> None:
        """Tell a ground station heard for the first time every file fault so far (a
        mission file kept aside, a log stopped) and the latest STATUSTEXT; at most every
        :data:`GREET_PERIOD_S` (a flood of new source ports is no amplifier)."""
        gcs = self._gcs
        if gcs is None:
            return
        peers = set(gcs.endpoint.peers)
        self._greet_due = self._greet_due or bool(peers - self._greeted)
        self._greeted = peers
        if not self._greet_due or now < self._next_greet_s:
            return
        self._greet_due = False
        self._next_greet_s = now + GREET_PERIOD_S
        texts = [(n.severity, n.text) for n in self.logs.sticky] if self.logs else []
        last = self._last_text
        if last is not None and all(text != last.text for _, text in texts):
            texts.append((last.severity, last.text))
        for severity, text in texts:
            gcs.send_statustext(severity, text)

    # ------------------------------------------------------------------ housekeeping
    def _on_setup_signing(self) -> None:
        """Apply or refuse the GCS's SETUP_SIGNING requests (offboard/core/setup_signing.py)."""
        if self._gcs is None or not self._gcs.setup_requests:
            return
        requests = self._gcs.take_setup_requests()
        self.signing.on_setup(requests, self.armed, self.status_text)

    def _housekeeping(self, now: float) -> None:
        self.signing.poll(now)  # signing timestamps, saved every few seconds when changed
        if self.params is not None:  # after the tick: list slots, a rebuilt controller
            self.params.poll(now)
        if self.logs is not None:  # file faults: already logged, told once here
            for notice in self.logs.poll(now):
                if self._gcs is not None:
                    self._gcs.send_statustext(notice.severity, notice.text)
        if self._greet_due:
            self._greet_new_peers(now)
        if now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + HEARTBEAT_PERIOD_S
            status, base, custom = self._our_heartbeat()
            self.vehicle.send_heartbeat(status, base, custom)
            if self._gcs is not None:
                self._gcs.send_heartbeat(status, base, custom)
            self.handler.on_idle(now)
        if not self.commanding:
            self.notifier.watchdog(now)  # rate-limited; the tick pings while flying
        if not self.vehicle_seen and now >= self._next_waiting_s:
            self._next_waiting_s = now + WAITING_REPORT_S
            waited = round(now - self._start_s)
            url = self.config.link.vehicle_url
            _LOG.warning(
                f"waiting for the vehicle at {url} ({waited} s)",
                extra={"fields": {"url": url, "waited_s": waited}},
            )
        if now >= self._next_progress_s and self._gcs is not None:
            self._next_progress_s = now + PROGRESS_PERIOD_S
            self._send_progress()
        if self.session.state is SessionState.DISCONNECTED:
            return
        self.profile.poll(now)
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
            self._next_stream_s = now + STREAM_RETRY_S

    def _send_progress(self) -> None:
        t_s, state = self.session_time_s, self.latest_state
        if self._gcs is None or t_s is None or state is None:
            return
        progress = self.handler.progress(t_s, state)
        if progress is None:
            return
        distance_m, eta_s = progress
        stamp_ms = self.latest.time_boot_ms if self.latest is not None else 0
        self._gcs.send_named_value(stamp_ms, "wp_dist", distance_m)
        self._gcs.send_named_value(stamp_ms, "wp_eta", eta_s)

    def _our_heartbeat(self) -> tuple[int, int, int]:
        """(system_status, base_mode, custom_mode) of our HEARTBEAT, from the session."""
        state = self.session.state
        status = _SYSTEM_STATUS.get(state, MAV_STATE_ACTIVE)
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.session.armed:
            base |= MAV_MODE_FLAG_SAFETY_ARMED
        return int(status), base, heartbeat_custom_mode(state)

    # ------------------------------------------------------------------ ticks
    def _session_t(self, current: CompleteState) -> float:
        if self._origin_ms is None:
            self._origin_ms = current.time_boot_ms
        return self._time_offset_s + (current.time_boot_ms - self._origin_ms) / 1000.0

    def fresh_state(self, now: float) -> FloatArray | None:
        """The latest state (model frame) if it is younger than the staleness bound, else
        None (``now``: monotonic s)."""
        latest = self.latest
        if latest is None or now - latest.received_s > self.safety.stale_after_s:
            return None
        return latest.state

    def _assess(self, now: float, current: CompleteState | None) -> Assessment:
        return self.safety.assess(
            now,
            None if current is None else current.state,
            None if current is None else current.received_s,
            self.heartbeat_s,
        )

    @staticmethod
    def _reason(assessment: Assessment) -> str:
        return ",".join(f.value for f in assessment.faults) or "watchdog"

    def _thrust_fraction(self) -> float | None:
        if self._u_last is None or not self.commanding:
            return None
        return self._u_last_thrust_fraction

    def _source(self, plan: TickPlan, view: TickView) -> ReferenceSource:
        """The reference the tick flies."""
        mission = self.handler.on_tick(view)
        if plan.source is Source.MISSION and mission is not None:
            return mission
        if plan.source is Source.CONFIGURED:
            return ShiftedReference(self.static_reference, plan.configured_start_s)
        reference = plan.plan
        if reference is None:  # the mission is gone: hold where the vehicle is
            reference = hold_plan(view.t_s, view.state, self.config.mission.horizontal_accel_m_s2)
        source = self._sources.get(id(reference))
        if source is None:
            self._sources = {id(reference): StaticReference(reference)}
            source = self._sources[id(reference)]
        return source

    def _tick(self, now: float, current: CompleteState | None, overran: bool) -> None:
        """One control tick on ``current`` (the state to answer)."""
        tick_ns = time.time_ns()
        self.ticks += 1
        t_s = None if current is None else self._session_t(current)
        if t_s is not None:
            self.session_time_s = t_s
        fresh = None
        if current is not None and now - current.received_s <= self.safety.stale_after_s:
            fresh = current
        plan, actions = self.session.tick(
            now, t_s, None if fresh is None else fresh.state, self._thrust_fraction()
        )
        self.driver.act(actions, now)
        events: list[SafetyEvent] = []
        result: ControlResult | None = None
        source: ReferenceSource = self.static_reference
        latency_ns = 0
        age_s = 0.0
        verdict = "none"
        if plan.output is Output.CONTROL or plan.assess:
            assessment = self._assess(now, current)
            events.extend(assessment.events)
            verdict = assessment.verdict.value
            if assessment.verdict is Verdict.HANDOVER:
                self.driver.act(self.session.handover(now, self._reason(assessment)), now)
                plan = TickPlan(Output.SILENT)
            elif plan.output is not Output.CONTROL:
                self.driver.act(self.session.recovered(now), now)
                plan = self.session.plan(t_s, None if fresh is None else fresh.state)
        else:
            events.extend(self.safety.standby(now, self.session.state.value).events)
        commanding = False
        sent_rad_s: FloatArray | None = None
        if plan.output is Output.CONTROL and current is not None and t_s is not None:
            if self._first_command_t_s is None:
                self._first_command_t_s = t_s
            self.flight_time_s_value = t_s - self._first_command_t_s
            tick_time_s = t_s if self.lockstep else now
            age_s = (
                0.0
                if self.lockstep
                else self.stamp_age.age_s(current.time_boot_ms * 1e-3, now, current.received_s)
            )
            if not self.commanding:
                self.controller.reset(current.state, self._u_hover, tick_time_s, age_s)
            view = TickView(t_s, now, current.state, True, self.armed)
            source = self._source(plan, view)
            try:
                lead_s = self.controller.lead_s(age_s)
                pv = self._preview(source, t_s + lead_s)
                rotor_rad_s, rotor_age_s = (
                    self.rotors.for_state(now, current, age_s) if self._use_rotors else (None, 0.0)
                )
                result = self.controller.step(
                    current.state, pv, age_s, tick_time_s, rotor_rad_s, rotor_age_s
                )
                if not self.lockstep:
                    self.state_age.add_ns(round(age_s * 1e9))
            except ControlInputError as err:
                events.extend(self.safety.record_controller_error(now, str(err)))
                result = None
            encoder = self.profile.encoder
            setpoint = None
            if result is not None and encoder is not None:
                carried = self.controller.carried_state
                setpoint = encoder.control(result.u, current.state if carried is None else carried)
            if result is not None and setpoint is None:
                self.counters["commands_not_encoded"] += 1  # (no hover throttle yet)
                result = None
            if result is not None and setpoint is not None:
                latency_ns = self._send(current, setpoint)
                sent_ns = current.arrival_ns + latency_ns
                self._u_last = result.u
                # (for the next tick's session, computed now: after the send)
                self._u_last_thrust_fraction = (
                    float(np.sum(np.square(result.u))) / self._hover_thrust
                )
                commanding = True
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
        elif (
            plan.output in (Output.IDLE, Output.HOVER)
            and current is not None
            and not (self.lockstep and self.session.state is SessionState.ARMING)
        ):
            # (In lockstep the emulator waits for the first command after the arm: its
            # command-loss timer cannot run meanwhile, and the flight starts on that command.)
            idle = plan.output is Output.IDLE
            setpoint = self.profile.idle if idle else self.profile.hover
            if setpoint is not None:
                latency_ns = self._send(current, setpoint)
                sent_rad_s = self._idle_rad_s if idle else self._u_hover
        self.commanding = commanding
        self.notifier.watchdog(now)
        if current is None:
            self.report(tuple(events), now)
            return
        if result is not None and self._gcs is not None and self.ticks % self._decimation == 0:
            self._gcs.send_solver_telemetry(
                current.time_boot_ms * 1000,
                result.solve_time_s * 1e3,
                result.slack,
                STATUS_CODES[result.status],
            )
        if self.flight_log is not None:
            if result is not None:
                sent_rad_s = result.u
            ref_t = t_s if t_s is not None else 0.0
            self.flight_log.write(
                t_s=self.flight_time_s_value or 0.0,  # since the first commanded tick
                stamp_ms=current.time_boot_ms,
                monotonic_s=now,
                verdict=verdict,
                status=result.status.value if result is not None else "none",
                state=current.state,
                reference=source.reference_at(ref_t),
                u_rad_s=sent_rad_s,
                solve_time_s=0.0 if result is None else result.solve_time_s,
                slack=0.0 if result is None else result.slack,
                iterations=0 if result is None else result.iterations,
                state_age_s=age_s,
                session=self.session.state.value,
                command_latency_s=latency_ns * 1e-9 if sent_rad_s is not None else None,
            )
        if commanding and self.lockstep:
            self._prepare_preview(source, current.time_boot_ms)
        self.report(tuple(events), now)
        if commanding:
            collect_ahead()

    def _preview(self, source: ReferenceSource, t_s: float) -> FloatArray:
        """The tick's preview from ``t_s`` (session s): the one :meth:`_prepare_preview`
        computed after the last send when it was for the same source and time, else now."""
        prepared = self._prepared
        self._prepared = None
        if prepared is not None:
            prepared_source, prepared_t_s, rows = prepared
            if prepared_t_s == t_s and _same_source(prepared_source, source):
                return rows
        return source.preview(t_s, self.period_s, self.controller.horizon)

    def _prepare_preview(self, source: ReferenceSource, stamp_ms: int) -> None:
        """Lockstep, after the send: the next tick's preview, for the state one period after
        ``stamp_ms`` (the emulator's next stamp), off the next tick's latency path. Only for
        the pure configured or session references (a time function: the same rows whenever
        computed); a mission's reference is asked at its tick."""
        if not isinstance(source, StaticReference | ShiftedReference) or self._origin_ms is None:
            return
        next_ms = stamp_ms + round(self.period_s * 1000)
        t_s = self._time_offset_s + (next_ms - self._origin_ms) / 1000.0  # as _session_t
        t_s += self.controller.lead_s(0.0)  # (lockstep: the state's age is 0)
        rows = source.preview(t_s, self.period_s, self.controller.horizon)
        self._prepared = (source, t_s, rows)

    def _send(self, current: CompleteState, setpoint: Setpoint) -> int:
        """Send ``setpoint`` stamped with ``current``'s time; returns ns from the state's
        arrival to the command's departure (the kernel's stamps where the link has them)."""
        departed_ns = self._emit(current.time_boot_ms, setpoint)
        self._answered_stamp_ms = current.time_boot_ms
        self._last_command = (current.time_boot_ms, setpoint)
        return (time.time_ns() if departed_ns is None else departed_ns) - current.arrival_ns

    def _emit(self, stamp_ms: int, setpoint: Setpoint) -> int | None:
        """The message of ``setpoint``, stamped with the state's time_boot_ms; when it left,
        ns, None if not sent."""
        if isinstance(setpoint, MotorControls):
            return self.vehicle.send_actuator_controls(
                stamp_ms * 1000, setpoint.group_mlx, list(setpoint.controls)
            )
        return self.vehicle.send_attitude_target(
            stamp_ms, setpoint.body_rates_frd_rad_s, setpoint.thrust
        )

    def report(self, events: tuple[SafetyEvent, ...], now: float) -> None:
        """Keep, log and (but verdicts: the session says those) tell the GCS the safety
        monitor's events (``now``: monotonic s)."""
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
            if self._gcs is not None and event.kind != "verdict":
                self._gcs.send_statustext(int(event.severity), event.text)

    def close(self) -> None:
        """Save the signing timestamps; close the flight log, the links and the notify
        socket."""
        self.signing.close()
        if self.flight_log is not None:
            self.flight_log.close()
        self.vehicle.endpoint.close()
        if self._gcs is not None:
            self._gcs.endpoint.close()
        self.notifier.close()

    def _finish(self, reason: str) -> RunSummary:
        self.notifier.stopping()
        summary = RunSummary(clock=self.config.daemon.clock)
        summary.session_state = self.session.state.value
        summary.exit_reason = reason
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
        summary.rotor_measurements_used = self.rotors.used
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
        summary.counters = {**self.safety.counters, **self.counters}
        if self.vehicle_clock.outliers:
            summary.counters["vehicle_stamp_outliers"] = self.vehicle_clock.outliers
        if self.logs is not None:
            summary.counters.update(self.logs.counters())
        links = [("vehicle", self.vehicle.endpoint.counters)]
        if self._gcs is not None:
            links.append(("gcs", self._gcs.endpoint.counters))
        summary.counters.update(self.signing.counters(links))
        link = self.vehicle.endpoint.counters
        if link.rx_foreign:
            summary.counters["vehicle_rx_foreign"] = link.rx_foreign
        if self.refusals is not None and self.refusals.count:
            summary.counters["gcs_refused"] = self.refusals.count
        if link.link_drops:
            summary.counters["vehicle_link_drops"] = link.link_drops
            summary.counters["vehicle_link_reconnects"] = link.link_reconnects
        if self.flight_log is not None:
            summary.log_path = str(self.flight_log.path)
        return summary


__all__ = ["COMMANDING", "Daemon", "RunSummary"]
