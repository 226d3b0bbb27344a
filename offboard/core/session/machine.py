"""The vehicle session: a pure, time-injected state machine (events in, actions out).

The daemon feeds it the vehicle's HEARTBEATs (:meth:`VehicleSession.on_heartbeat`), the
vehicle's COMMAND_ACKs (:meth:`~VehicleSession.on_ack`), operator requests
(:meth:`~VehicleSession.request`) and one :meth:`~VehicleSession.tick` per control period
with the latest state; each returns the :data:`Action` values to carry out (commands to the
vehicle, answers to a pending request, texts for the GCS, mission steps) and the tick
returns the :class:`TickPlan`: whether to stay silent, stream idle (or hover) commands, or
run the controller, and on which reference. Two clocks: ``now_s`` (monotonic, s) times the
protocol (resends, ACK timeouts, the heartbeat); ``t_s`` (the session clock: the vehicle's
time since its first state, s) times the flight (ramps, touchdown, the disarm timers).

The states, the transition table and the rules are in the README ('The vehicle session');
:data:`TRANSITIONS` is the table, and every change of state goes through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from offboard.config.schema import SessionConfig
from offboard.core.autopilots.base import ParamReadings
from offboard.core.mission.trajectory import Plan, Pose
from offboard.core.model import PHI, THETA, ZD, FloatArray, Z
from offboard.core.session.actions import (
    Action,
    ClearFaults,
    Kind,
    MissionAction,
    MissionStep,
    Notice,
    Output,
    Reply,
    Request,
    Source,
    Ticket,
    TickPlan,
    Transition,
)
from offboard.core.session.autopilot import (
    AutopilotAdapter,
    GenericAutopilot,
    VehicleCommand,
    VehicleStatus,
)
from offboard.core.session.modes import SessionState
from offboard.core.session.ramps import hold_plan, landing_plan, pose_of, takeoff_plan
from offboard.core.session.transitions import COMMANDING, TRANSITIONS
from offboard.mavlink.messages.enums import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_CANCELLED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    command_result_name,
)

S = SessionState

RESEND_S = 0.5
"""A vehicle command not yet answered is re-sent this often, s."""
ACK_TRUST_S = 1.5
"""After an accepted arm ACK, a disarmed HEARTBEAT younger than this is not believed (it may
have left the vehicle before the ACK), s."""
TAKEOFF_TOLERANCE_M = 0.5
"""Takeoff is complete once its ramp ended and the height is within this of the target, m."""
TAKEOFF_GRACE_S = 10.0
"""... or this long after the ramp ended, s."""
TAKEOVER_TIMEOUT_S = 3.0
"""A vehicle that does not return to offboard control in this long is left to itself, s."""
CONFIGURED_START_TOLERANCE_M = 1.0
"""The configured reference is flown only from within this distance of its start, m."""


SEVERITY_CRITICAL, SEVERITY_WARNING, SEVERITY_NOTICE, SEVERITY_INFO = 2, 4, 5, 6
_STATE_SEVERITY = {
    S.HANDOVER: SEVERITY_CRITICAL,
    S.VEHICLE_FAILSAFE: SEVERITY_CRITICAL,
    S.CRASHED: SEVERITY_CRITICAL,
    S.DISCONNECTED: SEVERITY_WARNING,
}


@dataclass
class _Pending:
    """A vehicle command in flight: what, for whom, and its timers (monotonic s)."""

    command: VehicleCommand
    ticket: Ticket | None
    started_s: float
    next_send_s: float
    then: Kind | None = None
    """Arming: what to do once armed (takeoff, mission start), if anything."""
    altitude_m: float | None = None
    force: bool = False
    """Arming: the arm that follows the mode command (``arm_mode``) is forced."""


@dataclass
class _Flight:
    """What the session remembers about the flight in progress (session clock, s)."""

    ground_z_m: float
    plan: Plan | None = None
    then: Kind | None = None
    """After arming or the takeoff: take off, or start the mission."""
    altitude_m: float | None = None
    """The takeoff height asked for, m (None: ``takeoff_altitude_m``)."""
    automatic: bool = False
    """Armed by ``arm_on_start``: fly the configured reference once up."""
    just_armed: bool = False
    """An arm was accepted: the next tick with a state places the vehicle."""
    target_z_m: float = 0.0
    configured_start_s: float = 0.0
    below_since_s: float | None = None
    disarm_at_s: float | None = None
    previous: SessionState | None = None
    """HANDOVER: the commanding state to return to."""
    takeover_until_s: float | None = None
    """Monotonic deadline of a requested return to offboard control."""
    takeover_ask_t_s: float | None = None
    """Session-clock time from which DO_SET_MODE offboard is asked: once the commands of the
    take-over have streamed ``arm_stream_s`` (the vehicle, like PX4, refuses offboard control
    without a live stream); None once asked."""


class VehicleSession:
    """The vehicle session (module docstring).

    Args:
        config: the ``session:`` section.
        heartbeat_timeout_s: the vehicle is lost after this long without a HEARTBEAT, s.
        auto_arm: arm once, as soon as possible (``daemon.arm_on_start``).
        brake_accel_m_s2: deceleration assumed for a hold at speed, m/s^2.
        autopilot: how the vehicle shows its modes and takes requests (its adapter).
        hover_throttle: the configured hover throttle (``autopilot.hover_throttle``), the
            fallback when the vehicle does not report its own (None: none configured).
        configured_start: where the configured reference starts (model frame), if known.
        max_altitude_m: the envelope's ceiling (model-frame z, m): no takeoff above it.
    """

    def __init__(
        self,
        config: SessionConfig,
        heartbeat_timeout_s: float,
        auto_arm: bool = False,
        brake_accel_m_s2: float = 1.0,
        autopilot: AutopilotAdapter | None = None,
        configured_start: Pose | None = None,
        max_altitude_m: float = math.inf,
        hover_throttle: float | None = None,
    ) -> None:
        self.config = config
        self.max_altitude_m = max_altitude_m
        self.configured_start = configured_start
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.autopilot: AutopilotAdapter = autopilot or GenericAutopilot()
        self.configured_hover_throttle = hover_throttle
        self.params = ParamReadings()
        """The adapter's parameters as read from the vehicle (the daemon reads them)."""
        self._mode_ack_s: float | None = None
        self._auto_arm_told = False
        self.state = S.DISCONNECTED
        self.vehicle: VehicleStatus | None = None
        self._heartbeat_s: float | None = None
        self._auto_arm = auto_arm
        self._brake_accel_m_s2 = brake_accel_m_s2
        self._out: list[Action] = []
        self._pending: _Pending | None = None
        self._flight = _Flight(config.ground_altitude_m)
        self._stream_since_t: float | None = None
        self._armed_ack_s: float | None = None
        self._flew = False
        """Whether this session has commanded the vehicle (a vehicle armed in the air at the
        first contact is a restart to adopt; later, a failsafe to respect)."""
        self._last_height_m: float | None = None
        self._last_descent_m_s = 0.0
        self.stopping = False
        self.stopped = False
        self._stop_deadline_s = math.inf
        self.crash_reason = ""
        self.refused_transitions: list[tuple[SessionState, SessionState]] = []
        """Changes of state asked for outside :data:`TRANSITIONS` (bugs: refused, reported)."""
        self._crash_cleared = False
        """The operator cleared the crash the vehicle still reports."""

    # ------------------------------------------------------------------ views
    @property
    def armed(self) -> bool:
        """Whether the vehicle is armed (its HEARTBEAT, or an arm ACK just accepted)."""
        return self.vehicle is not None and self.vehicle.armed

    @property
    def ground_z_m(self) -> float:
        """Model-frame z of the ground, m."""
        return self._flight.ground_z_m

    def _drain(self) -> list[Action]:
        out, self._out = self._out, []
        return out

    def _go(self, now_s: float, new: SessionState, reason: str) -> None:
        if new is self.state:
            return
        if (self.state, new) not in TRANSITIONS:
            # a bug, never a crash in the air: stay, say so, count it (the tests fail on it)
            self.refused_transitions.append((self.state, new))
            text = f"session: no {self.state.value}>{new.value}"
            self._out.append(Notice(SEVERITY_CRITICAL, text[:50]))
            return
        previous, self.state = self.state, new
        if new in COMMANDING:
            self._flew = True
        self._out.append(Transition(now_s, previous, new, reason))
        severity = _STATE_SEVERITY.get(new, SEVERITY_INFO)
        self._out.append(Notice(severity, f"{new.value}: {reason}"[:50]))

    def _reply(self, ticket: Ticket | None, result: int, reason: str = "") -> None:
        if ticket is not None:
            self._out.append(Reply(ticket, result, reason))
            if reason and result != MAV_RESULT_ACCEPTED:
                self._out.append(Notice(SEVERITY_WARNING, reason[:50]))

    def _drop_pending(self, result: int, reason: str) -> None:
        """Forget the command in flight, answering whoever waits for it."""
        pending, self._pending = self._pending, None
        if pending is not None:
            self._reply(pending.ticket, result, reason)

    def _send(self, now_s: float, command: VehicleCommand, ticket: Ticket | None) -> _Pending:
        self._drop_pending(MAV_RESULT_CANCELLED, f"{command.purpose} takes over")
        pending = _Pending(command, ticket, now_s, now_s + RESEND_S)
        self._pending = pending
        self._out.append(command)
        return pending

    # ------------------------------------------------------------------ vehicle events
    def on_heartbeat(self, now_s: float, status: VehicleStatus) -> list[Action]:
        """A HEARTBEAT of the vehicle arrived (monotonic ``now_s``, s)."""
        previous = self.vehicle
        trusted_ack = self._armed_ack_s is not None and now_s - self._armed_ack_s < ACK_TRUST_S
        if not status.armed and trusted_ack and previous is not None and previous.armed:
            status = VehicleStatus(True, status.custom_mode, status.system_status)
        offboard = self.autopilot.offboard_mode()
        trusted_mode = self._mode_ack_s is not None and now_s - self._mode_ack_s < ACK_TRUST_S
        if trusted_mode and previous is not None and previous.custom_mode == offboard:
            # the mode the vehicle accepted for an arm; this beat may have left before that
            status = VehicleStatus(status.armed, offboard, status.system_status)
        self.vehicle = status
        self._heartbeat_s = now_s
        if self.state is S.DISCONNECTED:
            self._go(now_s, S.STANDBY, "vehicle link up")
        elif previous is not None and previous.custom_mode != status.custom_mode:
            name = self.autopilot.mode_name(status)
            self._out.append(Notice(SEVERITY_NOTICE, f"vehicle mode {name}"))
        return self._drain()

    def on_ack(self, now_s: float, command: int, result: int) -> list[Action]:
        """The vehicle answered ``command`` with ``result`` (MAV_RESULT)."""
        pending = self._pending
        if pending is None or pending.command.command != command:
            return self._drain()
        self._pending = None
        accepted = result == MAV_RESULT_ACCEPTED
        purpose = pending.command.purpose
        if purpose == "arm":
            self._on_arm_answer(now_s, pending, accepted, result)
        elif purpose == "arm_mode":
            self._on_arm_mode_answer(now_s, pending, accepted, result)
        elif purpose == "disarm":
            self._reply(pending.ticket, result, "" if accepted else "vehicle refused to disarm")
            if accepted and self.vehicle is not None:
                self.vehicle = VehicleStatus(False, self.vehicle.custom_mode, 0)
                self._armed_ack_s = None
                if self.state in (S.ARMING, S.LANDED, *COMMANDING):
                    self._go(now_s, S.STANDBY, "disarmed")
        elif purpose == "offboard":
            if accepted:
                # Taken back once its HEARTBEAT shows it (the last one may still say it flies
                # itself): until then the take-over goes on, with a fresh deadline.
                if self._flight.takeover_until_s is not None:
                    self._flight.takeover_until_s = now_s + TAKEOVER_TIMEOUT_S
            else:
                self._flight.takeover_until_s = None
                if self.state in COMMANDING:
                    text = f"vehicle refused offboard: {command_result_name(result)}"
                    self._go(now_s, S.VEHICLE_FAILSAFE, text)
        else:  # land, hold (the stop action)
            refused = f"vehicle refused to {purpose}: handed over"
            self._finish_stop(now_s, f"vehicle {purpose}s by itself" if accepted else refused)
        return self._drain()

    def _on_arm_mode_answer(
        self, now_s: float, pending: _Pending, accepted: bool, result: int
    ) -> None:
        """The vehicle answered the mode an arm needs first: arm now, or refuse the arm."""
        if self.state is not S.ARMING:
            self._reply(pending.ticket, result)
            return
        offboard = self.autopilot.offboard_mode()
        if not accepted:
            mode = self.autopilot.mode_name(VehicleStatus(False, offboard, 0))
            verdict = command_result_name(result).removeprefix("MAV_RESULT_")
            self._reply(pending.ticket, result, f"arm refused: mode {mode} {verdict}")
            self._go(now_s, S.STANDBY, "arm refused")
            return
        self._mode_ack_s = now_s
        status = self.vehicle or VehicleStatus(False, offboard, 0)
        self.vehicle = VehicleStatus(status.armed, offboard, status.system_status)
        arm = self._send(now_s, self.autopilot.arm(True, pending.force), pending.ticket)
        arm.then, arm.altitude_m = pending.then, pending.altitude_m

    def _on_arm_answer(self, now_s: float, pending: _Pending, accepted: bool, result: int) -> None:
        if self.state is not S.ARMING:
            self._reply(pending.ticket, result)
            return
        if not accepted:
            reason = f"vehicle refused to arm: {command_result_name(result)}"
            self._reply(pending.ticket, result, reason)
            self._go(now_s, S.STANDBY, "arm refused")
            return
        self._armed_ack_s = now_s
        status = self.vehicle or VehicleStatus(True, 0, 0)
        self.vehicle = VehicleStatus(True, status.custom_mode, status.system_status)
        self._flight.then = pending.then
        self._flight.altitude_m = pending.altitude_m
        self._flight.just_armed = True  # the next tick places it (ground or air)
        self._reply(pending.ticket, MAV_RESULT_ACCEPTED)

    # ------------------------------------------------------------------ requests
    def request(
        self, now_s: float, t_s: float | None, request: Request, state: FloatArray | None
    ) -> list[Action]:
        """An operator request; the answer (a :class:`Reply`) is among the actions now or
        comes from a later call.

        Args:
            now_s: monotonic time, s.
            t_s: session clock, s (None before the first state).
            request: what is asked.
            state: the latest fresh model-frame state, or None if there is none.
        """
        handler = {
            Kind.ARM: self._request_arm,
            Kind.DISARM: self._request_disarm,
            Kind.TAKEOFF: self._request_takeoff,
            Kind.MISSION_START: self._request_takeoff,
            Kind.LAND: self._request_land,
            Kind.HOLD: self._request_hold,
            Kind.CLEAR: self._request_clear,
        }[request.kind]
        handler(now_s, t_s, request, state)
        return self._drain()

    def _refuse(self, request: Request, result: int, reason: str) -> None:
        self._reply(request.ticket, result, reason)

    def _arm_checks(self, state: FloatArray | None) -> tuple[int, str] | None:
        if self.state is S.DISCONNECTED or self.vehicle is None:
            return MAV_RESULT_TEMPORARILY_REJECTED, "arm refused: no vehicle link"
        if self.state is S.CRASHED:
            return MAV_RESULT_DENIED, "arm refused: crash latched (offboard clear)"
        if self.state is S.VEHICLE_FAILSAFE:
            return MAV_RESULT_DENIED, "arm refused: vehicle in failsafe"
        if self.state is S.ARMING:
            return MAV_RESULT_TEMPORARILY_REJECTED, "arm refused: already arming"
        if state is None:
            return MAV_RESULT_TEMPORARILY_REJECTED, "arm refused: vehicle state stale"
        tilt_deg = math.degrees(max(abs(float(state[PHI])), abs(float(state[THETA]))))
        if tilt_deg > self.config.arm_max_tilt_deg:
            return MAV_RESULT_DENIED, f"arm refused: not level ({tilt_deg:.0f} deg)"
        refusal = self.autopilot.arm_refusal(self.params, self.configured_hover_throttle)
        if refusal is not None:
            return refusal
        if self._stream_since_t is None:
            return MAV_RESULT_TEMPORARILY_REJECTED, "arm refused: no command stream yet"
        return None

    @property
    def entry_stream_s(self) -> float:
        """How long commands stream before an arm (or a return to offboard control) is
        asked: ``arm_stream_s``, or longer if the autopilot needs it, s."""
        return max(self.config.arm_stream_s, self.autopilot.entry_stream_s)

    def _stream_ready(self, t_s: float | None) -> bool:
        since = self._stream_since_t
        return since is not None and t_s is not None and t_s - since >= self.entry_stream_s

    def on_vehicle_params(self, readings: ParamReadings) -> None:
        """What the daemon has read of the adapter's parameters (checked before an arm)."""
        self.params = readings

    def _request_arm(
        self,
        now_s: float,
        t_s: float | None,
        request: Request,
        state: FloatArray | None,
        then: Kind | None = None,
    ) -> None:
        if self.state is S.CRASHED:
            self._refuse(request, MAV_RESULT_DENIED, "arm refused: crash latched (offboard clear)")
            return
        if self.state is S.HANDOVER and self.armed:
            self._out.append(ClearFaults())
            self._reply(request.ticket, MAV_RESULT_ACCEPTED)
            return
        if self.armed and self.state not in (S.ARMING, S.STANDBY):
            self._reply(request.ticket, MAV_RESULT_ACCEPTED)
            return
        refusal = self._arm_checks(state)
        if refusal is None and not self._stream_ready(t_s):
            refusal = MAV_RESULT_TEMPORARILY_REJECTED, "arm refused: no command stream yet"
        if refusal is not None:
            self._refuse(request, *refusal)
            return
        self._arm(now_s, request.ticket, request.force, then, request.altitude_m)
        self._go(now_s, S.ARMING, f"{request.kind.value} requested")

    def _arm(
        self,
        now_s: float,
        ticket: Ticket | None,
        force: bool,
        then: Kind | None,
        altitude_m: float | None,
    ) -> None:
        self._out.append(ClearFaults())
        self._auto_arm = False
        self._mode_ack_s = None
        mode = self.autopilot.arm_mode()  # the entry sequence: its mode first, then the arm
        command = self.autopilot.arm(True, force) if mode is None else mode
        pending = self._send(now_s, command, ticket)
        pending.then = then
        pending.altitude_m = altitude_m
        pending.force = force

    def _request_disarm(
        self, now_s: float, t_s: float | None, request: Request, state: FloatArray | None
    ) -> None:
        if not self.armed and self.state is not S.ARMING:
            self._reply(request.ticket, MAV_RESULT_ACCEPTED)
            return
        if self.state in COMMANDING and not request.force:
            self._refuse(request, MAV_RESULT_DENIED, "disarm refused in flight (land, or force)")
            return
        if self.state is S.ARMING:
            self._drop_pending(MAV_RESULT_CANCELLED, "arm cancelled by a disarm")
        self._send(now_s, self.autopilot.arm(False, request.force), request.ticket)

    def _request_takeoff(
        self, now_s: float, t_s: float | None, request: Request, state: FloatArray | None
    ) -> None:
        then = Kind.MISSION_START if request.kind is Kind.MISSION_START else None
        height = (
            self.config.takeoff_altitude_m if request.altitude_m is None else request.altitude_m
        )
        ground = (
            self._flight.ground_z_m if self.state is S.LANDED else self.config.ground_altitude_m
        )
        if ground + height > self.max_altitude_m:
            ceiling = f"{self.max_altitude_m:g} m"
            self._refuse(request, MAV_RESULT_DENIED, f"takeoff: {height:g} m is above {ceiling}")
            return
        if self._pending is not None and self._pending.command.purpose == "disarm":
            self._refuse(request, MAV_RESULT_TEMPORARILY_REJECTED, "takeoff: disarming")
            return
        if self.state is S.STANDBY and not self.armed:
            self._request_arm(now_s, t_s, request, state, then=then or Kind.TAKEOFF)
            return
        if self.state is S.ARMING:
            if not self._flight.just_armed:
                self._refuse(request, MAV_RESULT_TEMPORARILY_REJECTED, "takeoff: still arming")
                return
            self._flight.then = then or Kind.TAKEOFF  # armed: it takes off once placed
            self._flight.altitude_m = request.altitude_m
            self._reply(request.ticket, MAV_RESULT_ACCEPTED)
            return
        if self.state is S.LANDED and state is not None and t_s is not None:
            self._flight.then = then
            self._start_takeoff(now_s, t_s, state, request.altitude_m)
            self._reply(request.ticket, MAV_RESULT_ACCEPTED)
            return
        if self.state in COMMANDING and then is not None:
            self._out.append(MissionAction(MissionStep.START))
            self._reply(request.ticket, MAV_RESULT_ACCEPTED)
            return
        self._refuse(request, MAV_RESULT_DENIED, f"takeoff refused: {self.state.value}")

    def _request_land(
        self, now_s: float, t_s: float | None, request: Request, state: FloatArray | None
    ) -> None:
        if self.state is S.LANDING or self.state is S.LANDED:
            self._reply(request.ticket, MAV_RESULT_ACCEPTED)
            return
        if self.state not in COMMANDING or state is None or t_s is None:
            self._refuse(request, MAV_RESULT_DENIED, f"land refused: {self.state.value}")
            return
        self._start_landing(now_s, t_s, state, "land requested")
        self._reply(request.ticket, MAV_RESULT_ACCEPTED)

    def _request_hold(
        self, now_s: float, t_s: float | None, request: Request, state: FloatArray | None
    ) -> None:
        if state is None or t_s is None:
            self._refuse(request, MAV_RESULT_TEMPORARILY_REJECTED, "hold refused: no state")
            return
        if self.state in COMMANDING:
            if self.state is S.MISSION:
                self._out.append(MissionAction(MissionStep.PAUSE))
            self._enter_hold(now_s, t_s, state, "hold requested")
            self._reply(request.ticket, MAV_RESULT_ACCEPTED)
            return
        if self.state is S.VEHICLE_FAILSAFE and self.armed and not self._on_ground(state):
            self._take_over(now_s, t_s, state, "operator takes it back")
            self._reply(request.ticket, MAV_RESULT_ACCEPTED)
            return
        self._refuse(request, MAV_RESULT_DENIED, f"hold refused: {self.state.value}")

    def _request_clear(
        self, now_s: float, t_s: float | None, request: Request, state: FloatArray | None
    ) -> None:
        self._out.append(ClearFaults())
        if self.state is S.CRASHED:
            if self.armed:
                self._refuse(request, MAV_RESULT_TEMPORARILY_REJECTED, "clear: still armed")
                return
            self.crash_reason = ""
            # the vehicle may go on reporting that crash (until it is armed again): cleared
            self._crash_cleared = True
            self._go(now_s, S.STANDBY, "crash cleared by the operator")
        self._reply(request.ticket, MAV_RESULT_ACCEPTED)

    # ------------------------------------------------------------------ stop
    def begin_stop(self, now_s: float) -> list[Action]:
        """The daemon is asked to stop (SIGTERM / SIGINT): ask the vehicle for the stop
        action; :attr:`stopped` once it answered or ``stop_ack_timeout_s`` passed."""
        if self.stopping:
            return self._drain()
        self.stopping = True
        self._stop_deadline_s = now_s + self.config.stop_ack_timeout_s
        action = self.config.stop_action
        if self.state in COMMANDING and self.armed and action != "handover":
            command = self.autopilot.land() if action == "land" else self.autopilot.hold()
            self._drop_pending(MAV_RESULT_CANCELLED, "offboard stopping")
            self._send(now_s, command, None)
            self._out.append(Notice(SEVERITY_WARNING, f"offboard stopping: vehicle to {action}"))
        elif self.state is S.LANDED and self.armed:
            self._send(now_s, self.autopilot.arm(False), None)
            self._out.append(Notice(SEVERITY_NOTICE, "offboard stopping: disarming"))
        else:
            what = "handing over" if self.state in COMMANDING else self.state.value
            self._finish_stop(now_s, f"offboard stopped ({what})")
        return self._drain()

    def _finish_stop(self, now_s: float, text: str) -> None:
        if not self.stopping or self.stopped:
            return
        self.stopped = True
        if text:
            self._out.append(Notice(SEVERITY_WARNING, text[:50]))

    # ------------------------------------------------------------------ ticks
    def tick(
        self,
        now_s: float,
        t_s: float | None,
        state: FloatArray | None,
        thrust_fraction: float | None = None,
    ) -> tuple[TickPlan, list[Action]]:
        """One control period.

        Args:
            now_s: monotonic time, s.
            t_s: session clock of ``state``, s (None before the first state).
            state: the latest fresh model-frame state, or None (stale or none yet).
            thrust_fraction: the last command's thrust over hover thrust (None: unknown).

        Returns:
            What to send this tick, and the actions.
        """
        self._check_link(now_s)
        self._resend(now_s)
        if self.stopping and now_s >= self._stop_deadline_s:
            self._finish_stop(now_s, "offboard stopped (no answer from the vehicle)")
        if self.state is not S.DISCONNECTED and self.vehicle is not None:
            self._follow_vehicle(now_s, t_s, state)
        if state is None:
            self._last_height_m = None  # no impact is inferred across a gap
        if state is not None and t_s is not None and self.state is not S.DISCONNECTED:
            self._check_crash(now_s, state)
            self._advance(now_s, t_s, state, thrust_fraction)
        plan = self._plan(t_s, state)
        if plan.output in (Output.IDLE, Output.HOVER) and t_s is not None:
            if self._stream_since_t is None:
                self._stream_since_t = t_s
        elif plan.output is Output.SILENT:
            self._stream_since_t = None
        return plan, self._drain()

    def plan(self, t_s: float | None, state: FloatArray | None) -> TickPlan:
        """What a tick sends in the current state (after :meth:`recovered`, say)."""
        return self._plan(t_s, state)

    def on_vehicle_restart(self) -> None:
        """The vehicle restarted (its clock went back): forget its stream and its motion."""
        self._stream_since_t = None
        self._last_height_m = None
        self._last_descent_m_s = 0.0

    def on_vehicle_message(self, now_s: float) -> None:
        """Any message of the vehicle arrived: the link is alive (a lost HEARTBEAT on a lossy
        link is not a lost vehicle while its state streams)."""
        if self._heartbeat_s is not None:
            self._heartbeat_s = max(self._heartbeat_s, now_s)

    def handover(self, now_s: float, reason: str) -> list[Action]:
        """The safety watchdogs stopped the commands (a fault): the vehicle's failsafe has
        it until they clear."""
        if self.state in COMMANDING:
            self._flight.previous = self.state
            self._go(now_s, S.HANDOVER, reason)
        return self._drain()

    def recovered(self, now_s: float) -> list[Action]:
        """The watchdogs are clear again: command again if the vehicle still follows us."""
        vehicle = self.vehicle
        previous = self._flight.previous
        if (
            self.state is S.HANDOVER
            and previous is not None
            and vehicle is not None
            and vehicle.armed
            and self.autopilot.follows_offboard(vehicle)
        ):
            self._go(now_s, previous, "watchdogs clear")
        return self._drain()

    def mission_landed(self, now_s: float, t_s: float, state: FloatArray) -> list[Action]:
        """The mission's land item has reached the ground: finish with the session's landing."""
        if self.state is S.MISSION:
            self._start_landing(now_s, t_s, state, "mission landing")
        return self._drain()

    def mission_started(self, now_s: float) -> list[Action]:
        """The mission service started (or resumed) the mission: it gives the reference."""
        if self.state in COMMANDING and self.state is not S.MISSION:
            self._go(now_s, S.MISSION, "mission started")
        return self._drain()

    # ------------------------------------------------------------------ internals
    def _check_link(self, now_s: float) -> None:
        if self.state is S.DISCONNECTED or self._heartbeat_s is None:
            return
        if now_s - self._heartbeat_s > self.heartbeat_timeout_s:
            if self._pending is not None:
                self._reply(self._pending.ticket, MAV_RESULT_FAILED, "vehicle link lost")
                self._pending = None
            self._go(now_s, S.DISCONNECTED, "vehicle heartbeat lost")
            self.vehicle = None
            self._stream_since_t = None
            self._finish_stop(now_s, "offboard stopped (no vehicle)")

    def _resend(self, now_s: float) -> None:
        pending = self._pending
        if pending is None:
            return
        if now_s - pending.started_s > self.config.arm_timeout_s:
            self._pending = None
            reason = f"vehicle did not answer {pending.command.purpose}"
            self._reply(pending.ticket, MAV_RESULT_FAILED, reason)
            if self.state is S.ARMING:
                self._go(now_s, S.STANDBY, reason)
            if pending.command.purpose in ("land", "hold"):
                self._finish_stop(now_s, f"offboard stopped ({reason})")
            return
        if now_s >= pending.next_send_s:
            pending.next_send_s = now_s + RESEND_S
            self._out.append(pending.command)

    def _on_ground(self, state: FloatArray) -> bool:
        height = float(state[Z]) - self._flight.ground_z_m
        return height < self.config.touchdown_height_m and abs(float(state[ZD])) < (
            self.config.touchdown_speed_m_s
        )

    def _follow_vehicle(self, now_s: float, t_s: float | None, state: FloatArray | None) -> None:
        """React to what the vehicle's HEARTBEAT says (failsafe, crash, disarm, armed)."""
        vehicle = self.vehicle
        if vehicle is None:
            return
        ap = self.autopilot
        if not ap.crashed(vehicle):
            self._crash_cleared = False
        elif self.state is not S.CRASHED and not self._crash_cleared:
            self._crash(now_s, "vehicle reports a crash")
            return
        if self.state is S.CRASHED:
            if vehicle.armed and self._pending is None:
                self._send(now_s, ap.arm(False, force=True), None)
            return
        flying = self.state in COMMANDING or self.state is S.HANDOVER
        taking_over = self._flight.takeover_until_s is not None
        if vehicle.armed and ap.flies_itself(vehicle) and flying and not taking_over:
            if not self.stopping:
                what = "failsafe" if ap.in_failsafe(vehicle) else ap.mode_name(vehicle)
                self._go(now_s, S.VEHICLE_FAILSAFE, f"vehicle {what}")
            return
        if taking_over:
            self._watch_takeover(now_s, t_s, vehicle)
        if not vehicle.armed and (flying or self.state in (S.LANDED, S.VEHICLE_FAILSAFE)):
            self._go(now_s, S.STANDBY, "vehicle disarmed")
            return
        if self._flight.just_armed and state is not None and t_s is not None:
            self._flight.just_armed = False
            self._place_armed(now_s, t_s, state)
            return
        if vehicle.armed and self.state is S.STANDBY and state is not None and t_s is not None:
            self._adopt(now_s, t_s, state)

    def _watch_takeover(self, now_s: float, t_s: float | None, vehicle: VehicleStatus) -> None:
        flight = self._flight
        deadline = flight.takeover_until_s
        if deadline is None:
            return
        if self.autopilot.follows_offboard(vehicle):
            flight.takeover_until_s = flight.takeover_ask_t_s = None
            self._out.append(Notice(SEVERITY_NOTICE, "vehicle back under offboard control"))
            if self._pending is not None and self._pending.command.purpose == "offboard":
                self._pending = None
        elif now_s > deadline:
            flight.takeover_until_s = flight.takeover_ask_t_s = None
            self._pending = None
            self._go(now_s, S.VEHICLE_FAILSAFE, "vehicle did not return to offboard")
        elif (
            flight.takeover_ask_t_s is not None
            and t_s is not None
            and t_s >= flight.takeover_ask_t_s
            and self._pending is None
        ):
            flight.takeover_ask_t_s = None
            self._send(now_s, self.autopilot.offboard(), None)

    def _place_armed(self, now_s: float, t_s: float, state: FloatArray) -> None:
        """Just armed: on the ground (LANDED, maybe taking off) or in the air."""
        old = self._flight
        if self._on_ground(state):
            self._flight = _Flight(float(state[Z]), automatic=old.automatic)
            self._flight.disarm_at_s = t_s + self.config.disarm_preflight_s
            self._go(now_s, S.LANDED, "armed on the ground")
            if old.then is not None:
                self._flight.then = old.then if old.then is Kind.MISSION_START else None
                self._start_takeoff(now_s, t_s, state, old.altitude_m)
            return
        if old.automatic and old.then is not Kind.MISSION_START:
            self._enter_configured(now_s, t_s, state, "armed in the air")
            return
        self._enter_hold(now_s, t_s, state, "armed in the air")
        if old.then is Kind.MISSION_START:
            self._out.append(MissionAction(MissionStep.START))

    def _enter_configured(self, now_s: float, t_s: float, state: FloatArray, why: str) -> None:
        """Fly the configured reference if it starts where the vehicle is, else hold."""
        start = self.configured_start
        here = pose_of(state).position_m
        if start is not None and math.dist(start.position_m, here) > CONFIGURED_START_TOLERANCE_M:
            away = math.dist(start.position_m, here)
            self._out.append(Notice(SEVERITY_WARNING, f"reference starts {away:.1f} m away"))
            self._enter_hold(now_s, t_s, state, f"{why}: holding")
            return
        self._flight.configured_start_s = t_s
        self._go(now_s, S.REFERENCE, f"{why}: configured reference")

    def _adopt(self, now_s: float, t_s: float, state: FloatArray) -> None:
        """The vehicle is armed but this session did not arm it."""
        ap = self.autopilot
        vehicle = self.vehicle
        if vehicle is None:
            return
        vetoed = ap.arm_refusal(self.params, self.configured_hover_throttle)
        if vetoed is not None:
            # what forbids an arm forbids commanding it: wait for its parameters, or leave it
            if vetoed[0] != MAV_RESULT_TEMPORARILY_REJECTED:
                why = vetoed[1].removeprefix("arm refused: ")
                self._go(now_s, S.VEHICLE_FAILSAFE, f"armed, left to itself: {why}")
            return
        if self._on_ground(state):
            self._flight = _Flight(float(state[Z]))
            self._flight.disarm_at_s = t_s + self.config.disarm_preflight_s
            self._go(now_s, S.LANDED, "vehicle armed on the ground")
            return
        if self._flew:
            if ap.flies_itself(vehicle):
                self._go(now_s, S.VEHICLE_FAILSAFE, f"vehicle {ap.mode_name(vehicle)}")
            else:
                self._enter_hold(now_s, t_s, state, "vehicle back: holding")
            return
        if self.config.restart_in_air == "leave":
            self._go(now_s, S.VEHICLE_FAILSAFE, "armed in the air: left to itself")
            return
        if ap.flies_itself(vehicle) and not ap.lost_commands(vehicle):
            # landing or holding on purpose (a stop action, a GCS), or another failsafe
            self._go(now_s, S.VEHICLE_FAILSAFE, f"in the air, {ap.mode_name(vehicle)}: left")
            return
        self._take_over(now_s, t_s, state, "armed in the air: holding")
        self._out.append(MissionAction(MissionStep.RESUME_AFTER_RESTART))

    def _take_over(self, now_s: float, t_s: float, state: FloatArray, reason: str) -> None:
        """Hold (commanding from this tick on) and, once those commands have streamed
        ``arm_stream_s``, ask a vehicle flying itself back to offboard control."""
        self._enter_hold(now_s, t_s, state, reason)
        vehicle = self.vehicle
        if vehicle is not None and not self.autopilot.follows_offboard(vehicle):
            self._flight.takeover_until_s = now_s + TAKEOVER_TIMEOUT_S
            self._flight.takeover_ask_t_s = t_s + self.entry_stream_s

    def _enter_hold(self, now_s: float, t_s: float, state: FloatArray, reason: str) -> None:
        self._flight.plan = hold_plan(t_s, state, self._brake_accel_m_s2)
        self._flight.below_since_s = None
        self._go(now_s, S.HOLD, reason)

    def _start_takeoff(
        self, now_s: float, t_s: float, state: FloatArray, altitude_m: float | None
    ) -> None:
        height = self.config.takeoff_altitude_m if altitude_m is None else altitude_m
        ground = self._flight.ground_z_m
        self._flight.target_z_m = ground + height
        self._flight.plan = takeoff_plan(self.config, t_s, pose_of(state), ground + height)
        self._flight.disarm_at_s = None
        self._go(now_s, S.TAKEOFF, f"to {height:.1f} m")

    def _start_landing(self, now_s: float, t_s: float, state: FloatArray, reason: str) -> None:
        ground = self._flight.ground_z_m
        self._flight.plan = landing_plan(self.config, t_s, state, ground, self._brake_accel_m_s2)
        self._flight.below_since_s = None
        self._go(now_s, S.LANDING, reason)

    def _crash(self, now_s: float, reason: str) -> None:
        self.crash_reason = reason
        self._drop_pending(MAV_RESULT_FAILED, f"crash: {reason}")
        self._flight.takeover_until_s = None
        self._go(now_s, S.CRASHED, reason)

    def _check_crash(self, now_s: float, state: FloatArray) -> None:
        if self.state is S.CRASHED:
            return
        c = self.config
        height = float(state[Z]) - self._flight.ground_z_m
        descent = -float(state[ZD])
        tilt_deg = math.degrees(max(abs(float(state[PHI])), abs(float(state[THETA]))))
        last = self._last_height_m
        self._last_height_m = height
        impact = max(descent, self._last_descent_m_s)
        self._last_descent_m_s = descent
        if height < c.crash_height_m and tilt_deg > c.crash_tilt_deg:
            self._crash(now_s, f"tipped over ({tilt_deg:.0f} deg)")
        elif (
            last is not None
            and last >= c.touchdown_height_m > height
            and impact > c.crash_speed_m_s
        ):
            self._crash(now_s, f"hit the ground at {impact:.1f} m/s")

    def _advance(
        self, now_s: float, t_s: float, state: FloatArray, thrust_fraction: float | None
    ) -> None:
        """Timers and completions of the current state (session clock)."""
        flight = self._flight
        if self.state is S.STANDBY and self._auto_arm and not self.armed:
            vetoed = self.autopilot.arm_refusal(self.params, self.configured_hover_throttle)
            if vetoed is not None and vetoed[0] == MAV_RESULT_DENIED and not self._auto_arm_told:
                self._auto_arm_told = True  # once: the operator must fix a parameter
                self._out.append(Notice(SEVERITY_WARNING, vetoed[1][:50]))
            if self._stream_ready(t_s) and self._arm_checks(state) is None:
                flight.automatic = True
                then = Kind.TAKEOFF if self._on_ground(state) else None
                altitude = None
                if then is not None and self.configured_start is not None:
                    altitude = self.configured_start.position_m[2] - float(state[Z])
                self._arm(now_s, None, False, then, altitude if altitude and altitude > 0 else None)
                self._go(now_s, S.ARMING, "arm_on_start")
        elif self.state is S.LANDED:
            due = flight.disarm_at_s is not None and t_s >= flight.disarm_at_s
            if due and self.armed and self._pending is None:
                flight.disarm_at_s = None
                self._send(now_s, self.autopilot.arm(False), None)
        elif self.state is S.TAKEOFF and flight.plan is not None:
            ended = t_s >= flight.plan.segments[0].end_s
            close = abs(float(state[Z]) - flight.target_z_m) < TAKEOFF_TOLERANCE_M
            late = t_s >= flight.plan.segments[0].end_s + TAKEOFF_GRACE_S
            if ended and (close or late):
                self._after_takeoff(now_s, t_s, state)
        elif self.state is S.LANDING:
            self._detect_touchdown(now_s, t_s, state, thrust_fraction)

    def _after_takeoff(self, now_s: float, t_s: float, state: FloatArray) -> None:
        then = self._flight.then
        self._flight.then = None
        if then is Kind.MISSION_START:
            self._enter_hold(now_s, t_s, state, "takeoff complete")
            self._out.append(MissionAction(MissionStep.START))
        elif self._flight.automatic:
            self._enter_configured(now_s, t_s, state, "takeoff complete")
        else:
            plan = self._flight.plan
            self._go(now_s, S.HOLD, "takeoff complete")
            self._flight.plan = plan  # holds at the top of the climb

    def _detect_touchdown(
        self, now_s: float, t_s: float, state: FloatArray, thrust_fraction: float | None
    ) -> None:
        c = self.config
        low_thrust = thrust_fraction is None or thrust_fraction < c.touchdown_thrust_fraction
        if self._on_ground(state) and low_thrust:
            if self._flight.below_since_s is None:
                self._flight.below_since_s = t_s
            elif t_s - self._flight.below_since_s >= c.touchdown_time_s:
                self._flight.disarm_at_s = t_s + c.disarm_landed_s
                self._flight.plan = None
                self._go(now_s, S.LANDED, "touchdown")
        else:
            self._flight.below_since_s = None

    def _plan(self, t_s: float | None, state: FloatArray | None) -> TickPlan:
        st = self.state
        vehicle = self.vehicle
        if st in COMMANDING:
            if st is S.MISSION:
                return TickPlan(Output.CONTROL, Source.MISSION, assess=True)
            if st is S.REFERENCE:
                start = self._flight.configured_start_s
                return TickPlan(Output.CONTROL, Source.CONFIGURED, None, start, assess=True)
            return TickPlan(Output.CONTROL, Source.SESSION, self._flight.plan, assess=True)
        if st is S.HANDOVER:
            return TickPlan(Output.SILENT, assess=True)
        if st is S.LANDED:
            return TickPlan(Output.IDLE)
        if st in (S.STANDBY, S.ARMING) and vehicle is not None:
            if vehicle.armed and st is S.STANDBY:
                return TickPlan(Output.SILENT)  # not ours yet: adopted on the next tick
            airborne = state is not None and not self._on_ground(state)
            return TickPlan(Output.HOVER if airborne and st is S.ARMING else Output.IDLE)
        return TickPlan(Output.SILENT)


__all__ = ["VehicleSession"]
