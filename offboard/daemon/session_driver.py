"""The session's shell in the daemon: ground-station requests in, the session's actions out.

:class:`SessionDriver` hands the COMMAND_LONG / COMMAND_INT that are session requests
(:mod:`offboard.core.session.commands`) to the session, keeps one open ticket per requester and
command (a re-send while the answer is pending is dropped: the answer will come), answers each
with the COMMAND_ACK the session decides (for ARM / DISARM: the vehicle's own answer), and
carries out the session's actions: COMMAND_LONGs to the vehicle, STATUSTEXTs, mission steps,
clearing the latched faults, and the log, counters and notify status of every transition.
Everything else a ground station sends goes to the GCS handler (missions).
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from dataclasses import dataclass
from typing import Protocol

from offboard.config import Config
from offboard.core.model import FloatArray
from offboard.core.safety import SafetyEvent, SafetyMonitor, Severity
from offboard.core.session.actions import (
    Action,
    ClearFaults,
    MissionAction,
    MissionStep,
    Notice,
    Reply,
    Ticket,
    Transition,
)
from offboard.core.session.autopilot import VehicleCommand
from offboard.core.session.commands import BadRequestError, session_request
from offboard.core.session.machine import VehicleSession
from offboard.core.session.modes import SessionState
from offboard.daemon.links import GcsLink, GcsRequest, VehicleLink
from offboard.daemon.seams import GcsHandler
from offboard.io.notify import Notifier
from offboard.mavlink.messages import CommandAck, CommandInt, CommandLong, Peer
from offboard.mavlink.messages.enums import (
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    STATUSTEXT_MAX_CHARS,
    command_name,
    command_result_name,
)

_LOG = logging.getLogger("offboard.daemon.loop")

ANSWER_KEPT_S = 10.0
"""A re-sent request (confirmation > 0) within this long of its answer gets the same answer."""
TICKET_TIMEOUT_S = 10.0
"""A request still unanswered after this long is answered MAV_RESULT_FAILED (a safety net)."""


def _notice(reason: str) -> Notice:
    """The STATUSTEXT that tells a ground station why its request was refused."""
    return Notice(Severity.WARNING, reason[:STATUSTEXT_MAX_CHARS])


@dataclass(frozen=True)
class _Requester:
    """Who a session request's answer goes to: the GCS peer and the component it addressed."""

    peer: Peer
    component_id: int
    command: int


class SessionHost(Protocol):
    """What the driver needs of the daemon."""

    config: Config
    session: VehicleSession
    vehicle: VehicleLink
    safety: SafetyMonitor
    notifier: Notifier
    handler: GcsHandler
    transitions: deque[Transition]
    counters: Counter[str]

    @property
    def gcs(self) -> GcsLink | None:
        """The GCS link, or None."""
        ...

    @property
    def session_time_s(self) -> float | None:
        """Session clock of the latest state, s."""
        ...

    @property
    def latest_state(self) -> FloatArray | None:
        """The latest complete state (model frame)."""
        ...

    def fresh_state(self, now: float) -> FloatArray | None:
        """The latest state if it is not stale."""
        ...

    def status_text(self, severity: int, text: str) -> None:
        """A STATUSTEXT to ground stations and a log line."""
        ...

    def report(self, events: tuple[SafetyEvent, ...], now: float) -> None:
        """Log and count safety events."""
        ...


class SessionDriver:
    """Ground-station requests to the session, the session's actions to the links.

    Args:
        host: the daemon.
    """

    def __init__(self, host: SessionHost) -> None:
        self.host = host
        self._last_now = 0.0
        self._open_tickets: dict[tuple[Peer, int], float] = {}
        """Requests waiting for their answer, with when they came (monotonic s)."""
        self._answered: dict[tuple[Peer, int], tuple[float, _Requester, int]] = {}
        """The last answer to each (requester, command): when, to whom, the MAV_RESULT."""

    def _addressed_component(self, target: Peer) -> int | None:
        """The component a GCS command addressed if it is ours (or the vehicle's autopilot,
        as which we present on the GCS link), else None."""
        link = self.host.config.link
        if target.system_id not in (0, link.system_id):
            return None
        if target.component_id == 0:
            return link.component_id
        if target.component_id in (link.component_id, link.vehicle_component_id):
            return target.component_id
        return None

    def on_gcs(self, msg: GcsRequest, now: float) -> None:
        """Session commands go to the session; everything else to the GCS handler."""
        if isinstance(msg, CommandLong | CommandInt):
            component = self._addressed_component(msg.target)
            if component is not None and self._session_command(msg, component, now):
                return
        self.host.handler.on_gcs_message(msg, now)
        if self.host.handler.mission_active():  # started or continued: it flies the mission
            self.act(self.host.session.mission_started(now), now)

    def _session_command(self, msg: CommandLong | CommandInt, component: int, now: float) -> bool:
        """Hand a GCS command to the session if it is a session request; True if it was."""
        key = (msg.source, msg.command)
        self._expire(now)
        if key in self._open_tickets:
            return True  # a re-send of a request still in progress: its answer will come
        answered = self._answered.get(key)
        resent = isinstance(msg, CommandLong) and msg.confirmation > 0
        if answered is not None and resent:
            # a re-send of a request already answered (our ACK was lost): the same answer
            # (COMMAND_INT has no confirmation field: each one is a new request)
            self._ack(answered[1], answered[2])
            return True
        ticket = Ticket(msg.command, _Requester(msg.source, component, msg.command))
        state = self.host.fresh_state(now)
        # MISSION_START is the session's while it is not flying yet (arm, take off, then the
        # mission), arming included: it then waits for the arm, not started behind its back.
        ground = self.host.session.state in (
            SessionState.STANDBY,
            SessionState.ARMING,
            SessionState.LANDED,
        )
        try:
            request = session_request(msg.command, msg.params, ticket, ground)
        except BadRequestError as err:  # answered with its reason, also as a STATUSTEXT
            reason = str(err)
            self.act([Reply(ticket, err.result, reason), _notice(reason)], now)
            return True
        if request is None:
            return False
        if request.kind.value == "mission_start" and not self.host.handler.mission_count():
            reason = "mission start: no mission"
            self.act([Reply(ticket, MAV_RESULT_DENIED, reason), _notice(reason)], now)
            return True
        _LOG.info(
            "operator request",
            extra={
                "fields": {
                    "request": request.kind.value,
                    "command": command_name(msg.command),
                    "from": f"{msg.source.system_id}/{msg.source.component_id}",
                    "session": self.host.session.state.value,
                }
            },
        )
        self._open_tickets[key] = now
        self.act(self.host.session.request(now, self.host.session_time_s, request, state), now)
        return True

    def act(self, actions: list[Action], now: float) -> None:
        """Carry out what the session asked for."""
        for action in actions:
            if isinstance(action, VehicleCommand):
                _LOG.info(
                    "vehicle command",
                    extra={
                        "fields": {"command": command_name(action.command), "for": action.purpose}
                    },
                )
                self.host.vehicle.send_command_long(action.command, action.params)
            elif isinstance(action, Reply):
                self._answer(action)
            elif isinstance(action, Notice):
                self.host.status_text(action.severity, action.text)
            elif isinstance(action, Transition):
                self._on_transition(action)
            elif isinstance(action, MissionAction):
                self._mission_step(action.step, now)
            elif isinstance(action, ClearFaults):
                self.host.report(self.host.safety.clear_latched(now), now)

    def _answer(self, reply: Reply) -> None:
        token = reply.ticket.token
        _LOG.info(
            "operator answer",
            extra={
                "fields": {
                    "command": command_name(reply.ticket.command),
                    "result": command_result_name(reply.result),
                    "reason": reply.reason,
                }
            },
        )
        if not isinstance(token, _Requester):
            return
        key = (token.peer, token.command)
        self._open_tickets.pop(key, None)
        self._answered[key] = (self._last_now, token, reply.result)
        self._ack(token, reply.result)

    def _ack(self, token: _Requester, result: int) -> None:
        if self.host.gcs is not None:
            sender = Peer(self.host.config.link.system_id, token.component_id)
            self.host.gcs.send(CommandAck(sender, token.peer, token.command, result), sender)

    def _expire(self, now: float) -> None:
        """Forget answers older than ANSWER_KEPT_S; answer FAILED to requests open longer
        than TICKET_TIMEOUT_S (none should be: the session answers each)."""
        self._last_now = now
        for key, (at_s, _, _) in list(self._answered.items()):
            if now - at_s > ANSWER_KEPT_S:
                del self._answered[key]
        for key, at_s in list(self._open_tickets.items()):
            if now - at_s > TICKET_TIMEOUT_S:
                del self._open_tickets[key]
                peer, command = key
                _LOG.error(
                    "operator request unanswered",
                    extra={"fields": {"command": command_name(command), "after_s": now - at_s}},
                )
                component = self.host.config.link.component_id
                self._ack(_Requester(peer, component, command), MAV_RESULT_FAILED)

    def _on_transition(self, transition: Transition) -> None:
        self.host.transitions.append(transition)
        self.host.counters[f"session_{transition.current.value}"] += 1
        severe = transition.current in (
            SessionState.HANDOVER,
            SessionState.VEHICLE_FAILSAFE,
            SessionState.CRASHED,
            SessionState.DISCONNECTED,
        )
        _LOG.log(
            logging.WARNING if severe else logging.INFO,
            "session",
            extra={
                "fields": {
                    "from": transition.previous.value,
                    "to": transition.current.value,
                    "reason": transition.reason,
                    "flight_time_s": self.host.session_time_s,
                }
            },
        )
        if transition.previous is SessionState.ARMING and transition.current is not (
            SessionState.STANDBY
        ):
            self.host.counters["vehicle_arms"] += 1
        self.host.notifier.status(f"{transition.current.value}: {transition.reason}")
        leaves_mission = transition.previous is SessionState.MISSION and transition.current not in (
            SessionState.HOLD,  # the hold request already paused it
            SessionState.HANDOVER,  # a glitch: it goes on where it was
        )
        if leaves_mission and self.host.handler.mission_active():
            t_s = self.host.session_time_s
            if t_s is not None:
                self.host.handler.pause_mission(transition.time_s, t_s)

    def _mission_step(self, step: MissionStep, now: float) -> None:
        t_s, state = self.host.session_time_s, self.host.latest_state
        if t_s is None or state is None:
            return
        if step is MissionStep.PAUSE:
            self.host.handler.pause_mission(now, t_s)
            return
        resume = step is MissionStep.RESUME_AFTER_RESTART
        if resume and not self.host.config.mission.resume_on_restart:
            if self.host.handler.mission_count():
                text = "mission kept, not resumed (resume_on_restart)"
                self.host.status_text(Severity.NOTICE, text)
            return
        if self.host.handler.start_mission(now, t_s, state, resume):
            self.act(self.host.session.mission_started(now), now)


__all__ = ["SessionDriver", "SessionHost"]
