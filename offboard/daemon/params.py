"""The parameter protocol on the GCS link, over the daemon's own tunables.

PARAM_REQUEST_LIST (#21), PARAM_REQUEST_READ (#20) and PARAM_SET (#23) are answered with
PARAM_VALUE (#22) carrying ``param_index`` and ``param_count``, for our compid (191) and, as
the mission protocol does, for the vehicle's (1): MAVSDK and QGC ask the component whose
HEARTBEAT names an autopilot. A request to every component (compid 0) is answered as the
vehicle's component, the one ground stations wait for. Every value is REAL32 on the wire
(:mod:`offboard.core.params.table` says why).

* A list is streamed paced: :data:`VALUES_PER_SLOT` values every :data:`SLOT_S` from the
  loop's :meth:`ParamService.poll`, after the tick of the iteration, never a burst that a
  socket buffer or a serial link would drop (100 values/s, 3.7 kB/s: within 57600 baud).
* A PARAM_SET is checked (:func:`offboard.core.params.validate.check_set`). Refused: the old
  value stays, its PARAM_VALUE is sent back and a STATUSTEXT says why. Accepted: the new
  PARAM_VALUE goes to every GCS peer, the value is persisted atomically
  (:class:`~offboard.io.param_store.ParamStore`) and is in force as its table entry says:
  at once (session, safety monitor, heartbeat timeout), on the controller rebuilt off the
  tick path (:mod:`offboard.daemon.rebuild`, swapped in between ticks while the daemon is not
  commanding), or from the next start.
* "In flight" is: the vehicle armed, or the daemon commanding it.

The stored values are laid over the config file at start (:func:`restore_parameters`): a
parameter set from a GCS wins over the file until it is set again (or the file removed).
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

from offboard.config import Config
from offboard.core.control.flight import FlightController
from offboard.core.params.table import PARAMS, Apply, ParamSpec, index_of
from offboard.core.params.validate import (
    WIRE_TYPE,
    Refused,
    check_set,
    float32,
    overlay,
    value_of,
    with_value,
)
from offboard.core.safety import SafetyMonitor, Severity
from offboard.core.session.machine import VehicleSession
from offboard.core.session.transitions import COMMANDING
from offboard.daemon.links import GcsLink
from offboard.daemon.rebuild import BuildController, ControllerBuilder
from offboard.errors import ConfigError, ParamStoreError
from offboard.io.param_store import ParamStore
from offboard.mavlink.messages import Peer
from offboard.mavlink.messages.param import (
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
)

_LOG = logging.getLogger("offboard.daemon.params")

VALUES_PER_SLOT = 2
"""PARAM_VALUEs of a list sent per slot."""
SLOT_S = 0.02
"""Time between two slots of a list stream, s."""

ParamRequest = ParamRequestRead | ParamRequestList | ParamSet
"""The GCS requests this service answers."""


class ParamHost(Protocol):
    """What the service needs of the daemon."""

    config: Config
    controller: FlightController
    session: VehicleSession
    safety: SafetyMonitor
    commanding: bool

    @property
    def gcs(self) -> GcsLink | None:
        """The GCS link, or None."""
        ...

    def status_text(self, severity: int, text: str) -> None:
        """A STATUSTEXT to ground stations and a log line."""
        ...


@dataclass(frozen=True)
class ParamSetup:
    """What the daemon's parameter service starts from (:func:`restore_parameters`).

    Attributes:
        store: where accepted values are persisted (None: nowhere).
        stored: the stored values in force, by name.
        problems: why stored values (or the whole file) were not used.
        build: builds a controller for a config (None: MPC parameters apply at restart).
    """

    store: ParamStore | None
    stored: Mapping[str, float] = field(default_factory=dict)
    problems: tuple[str, ...] = ()
    build: BuildController | None = None


def restore_parameters(
    config: Config, store: ParamStore, build: BuildController | None
) -> tuple[Config, ParamSetup]:
    """``config`` with the stored values over it, and the service's setup.

    A missing file changes nothing; a corrupt one, or a stored value the table refuses, is
    reported in ``problems`` (logged, and told to ground stations) and ignored.
    """
    loaded = store.load()
    problems: tuple[str, ...] = () if loaded.problem is None else (loaded.problem,)
    overlaid = overlay(config, loaded.values)
    return overlaid.config, ParamSetup(store, overlaid.applied, problems + overlaid.problems, build)


class ParamService:
    """Answers the parameter protocol for the daemon (see the module docstring).

    Args:
        host: the daemon.
        setup: the store, the stored values and the controller builder.
        clock: monotonic clock, s.
    """

    def __init__(
        self, host: ParamHost, setup: ParamSetup, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.host = host
        self._store = setup.store
        self._stored: dict[str, float] = dict(setup.stored)
        self.config = host.config
        """Every parameter as set (what PARAM_VALUE reports; ``restart`` ones not yet in
        force in ``host.config``)."""
        self._builder = ControllerBuilder(setup.build) if setup.build is not None else None
        self._ready: FlightController | None = None
        self._flying_candidate = host.config
        """The config of the controller waiting to be swapped in."""
        self._flying_config = host.config
        """The config the controller in force was built from."""
        self._streams: dict[tuple[Peer, int], deque[int]] = {}
        self._next_slot_s = clock()
        self._clock = clock
        self.swaps = 0
        """Controllers swapped in."""
        self._set_component = host.config.link.vehicle_component_id
        """The component the latest accepted PARAM_SET addressed (a revert answers from it)."""
        for problem in setup.problems:
            _LOG.error("parameter restore", extra={"fields": {"problem": problem}})
        if setup.problems:
            host.status_text(Severity.ERROR, f"Stored params: {len(setup.problems)} ignored")
        if self._stored:
            _LOG.info("parameters restored", extra={"fields": {"values": self._stored}})

    # ------------------------------------------------------------------ requests
    def _component(self, target: Peer) -> int | None:
        """The component a request addressed if we answer for it, else None."""
        link = self.host.config.link
        if target.system_id not in (0, link.system_id):
            return None
        if target.component_id == 0:
            return link.vehicle_component_id
        if target.component_id in (link.component_id, link.vehicle_component_id):
            return target.component_id
        return None

    def on_message(self, msg: ParamRequest, now: float) -> None:
        """One parameter request from a GCS."""
        component = self._component(msg.target)
        if component is None:
            return
        if isinstance(msg, ParamRequestList):
            self._streams[(msg.source, component)] = deque(range(len(PARAMS)))
            self._next_slot_s = min(self._next_slot_s, now)
        elif isinstance(msg, ParamRequestRead):
            self._read(msg, component)
        else:
            self._set(msg, component)

    def unchanged(self, msg: ParamSet) -> None:
        """Answer a PARAM_SET that is not taken (refused before it got here: not
        authorised) with the parameter's PARAM_VALUE as it is; nothing for a name we do
        not have or a component we do not answer for."""
        component = self._component(msg.target)
        if component is None:
            return
        try:
            index = index_of(msg.param_id)
        except KeyError:
            return
        self._send(PARAMS[index], component)

    def _read(self, msg: ParamRequestRead, component: int) -> None:
        if msg.index >= 0:
            if msg.index < len(PARAMS):
                self._send(PARAMS[msg.index], component)
            return
        try:
            index = index_of(msg.param_id)
        except KeyError:
            _LOG.debug("unknown parameter read", extra={"fields": {"name": msg.param_id}})
            return
        self._send(PARAMS[index], component)

    def _in_flight(self) -> bool:
        session = self.host.session
        return session.armed or session.state in COMMANDING or self.host.commanding

    def _set(self, msg: ParamSet, component: int) -> None:
        outcome = check_set(self.config, msg.param_id, msg.value, msg.param_type, self._in_flight())
        source = f"{msg.source.system_id}/{msg.source.component_id}"
        if isinstance(outcome, Refused):
            _LOG.warning(
                "parameter refused",
                extra={"fields": {"name": msg.param_id, "value": msg.value, "from": source,
                                  "reason": outcome.reason}},
            )  # fmt: skip
            self.host.status_text(Severity.WARNING, outcome.reason)
            if outcome.spec is not None:
                self._send(outcome.spec, component)
            return
        spec = outcome.spec
        self._set_component = component
        old = value_of(self.config, spec)
        self.config = outcome.config
        self._stored[spec.name] = outcome.value
        _LOG.info(
            "parameter set",
            extra={"fields": {"name": spec.name, "key": spec.key, "from": source, "old": old,
                              "value": outcome.value, "apply": spec.apply.value}},
        )  # fmt: skip
        self._apply(spec, outcome.value)
        self._persist()
        self._send(spec, component)

    # ------------------------------------------------------------------ applying
    def _apply(self, spec: ParamSpec, value: float) -> None:
        if spec.apply is Apply.RESTART or (spec.apply is Apply.CONTROLLER and not self._builder):
            self.host.status_text(Severity.NOTICE, f"{spec.name}: in force after a restart")
            return
        host = self.host
        try:
            host.config = with_value(host.config, spec, value)
        except ConfigError as err:  # a section also holding a value pending a restart
            self.host.status_text(Severity.NOTICE, f"{spec.name}: in force after a restart")
            _LOG.info("parameter deferred", extra={"fields": {"name": spec.name, "why": str(err)}})
            return
        if spec.apply is Apply.CONTROLLER and self._builder is not None:
            self._ready = None
            self._builder.request(host.config)
            return
        host.session.config = host.config.session
        host.session.heartbeat_timeout_s = host.config.link.heartbeat_timeout_s
        host.safety.reconfigure(host.config.safety, host.config.link.heartbeat_timeout_s)

    def _persist(self) -> None:
        if self._store is None:
            return
        try:
            self._store.save(self._stored)
        except ParamStoreError as err:
            _LOG.error("parameters not saved", extra={"fields": {"error": str(err)}})
            self.host.status_text(Severity.ERROR, "Params in force, not saved")

    def _take_build(self) -> None:
        builder = self._builder
        if builder is None:
            return
        built = builder.take()
        if built is None:
            return
        if built.controller is not None:
            self._ready = built.controller
            self._flying_candidate = built.config
            return
        # the build failed (or its controller failed its trial): the MPC values the
        # controller in force was built from come back, and the ground stations hear them
        reverted = [
            spec
            for spec in PARAMS
            if spec.apply is Apply.CONTROLLER
            and value_of(self.config, spec) != value_of(self._flying_config, spec)
        ]
        for spec in PARAMS:
            if spec.apply is Apply.CONTROLLER and spec.name in self._stored:
                self._stored[spec.name] = value_of(self._flying_config, spec)
        self.config = self.config.replace(mpc=self._flying_config.mpc)
        self.host.config = self.host.config.replace(mpc=self._flying_config.mpc)
        self._persist()
        self.host.status_text(Severity.ERROR, "MPC rebuild failed: old values kept")
        for spec in reverted:
            self._send(spec, self._set_component)

    # ------------------------------------------------------------------ the loop's calls
    @property
    def deadline_s(self) -> float:
        """When :meth:`poll` has something to do next (monotonic s; inf: nothing)."""
        if self._streams:
            return self._next_slot_s
        if self._ready is not None or (self._builder is not None and self._builder.busy):
            return self._clock() + SLOT_S
        return float("inf")

    def poll(self, now: float) -> None:
        """Between ticks: the next slot of each list stream, and a rebuilt controller swapped
        in if the daemon is not commanding."""
        self._take_build()
        if self._ready is not None and not self.host.commanding:
            self.host.controller = self._ready
            self._flying_config = self._flying_candidate
            self._ready = None
            self.swaps += 1
            _LOG.info("controller rebuilt", extra={"fields": {"swaps": self.swaps}})
        if not self._streams or now < self._next_slot_s:
            return
        self._next_slot_s = now + SLOT_S
        for key in list(self._streams):
            queue = self._streams[key]
            for _ in range(VALUES_PER_SLOT):
                if not queue:
                    break
                self._send(PARAMS[queue.popleft()], key[1])
            if not queue:
                del self._streams[key]

    def join(self, timeout_s: float) -> None:
        """Wait for a controller build in progress (tests)."""
        if self._builder is not None:
            self._builder.join(timeout_s)

    # ------------------------------------------------------------------ sending
    def value_message(self, spec: ParamSpec, component: int) -> ParamValue:
        """The PARAM_VALUE of ``spec`` from ``component``."""
        sender = Peer(self.host.config.link.system_id, component)
        return ParamValue(
            sender,
            spec.name,
            float32(value_of(self.config, spec)),
            WIRE_TYPE,
            len(PARAMS),
            index_of(spec.name),
        )

    def _send(self, spec: ParamSpec, component: int) -> None:
        gcs = self.host.gcs
        if gcs is not None:
            value = self.value_message(spec, component)
            gcs.send(value, value.source)


__all__ = [
    "SLOT_S",
    "VALUES_PER_SLOT",
    "ParamHost",
    "ParamRequest",
    "ParamService",
    "ParamSetup",
    "restore_parameters",
]
