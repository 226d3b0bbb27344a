"""Answers to the ground-station writes the authorisation policy refused.

:meth:`offboard.daemon.links.GcsLink.receive` hands the daemon each refused write as a
:class:`~offboard.daemon.links.Refused` (:mod:`offboard.core.authority` decides); here each
one gets its protocol's refusal, to the sender only (the link routes a reply by its target):

* a command: COMMAND_ACK MAV_RESULT_DENIED;
* a mission write (MISSION_COUNT, MISSION_ITEM(_INT), MISSION_CLEAR_ALL, MISSION_SET_CURRENT):
  MISSION_ACK MAV_MISSION_DENIED;
* a PARAM_SET: the parameter's PARAM_VALUE as it is (the protocol's "not changed").

and every ground station gets a STATUSTEXT naming the sender's system id: for each system id
a burst of :data:`TEXT_BURST`, then at most one every :data:`TEXT_PERIOD_S`, and for all of
them together at most :data:`TOTAL_BURST`, then one every :data:`TOTAL_PERIOD_S` (a flood of
refused writes, from any number of ids, cannot flood the operator); the log gets the same
lines (with the number refused since the last one). The text is not replayed to ground
stations that connect later (the daemon's latest STATUSTEXT is).
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from offboard.config import LinkConfig
from offboard.core.authority import Kind
from offboard.core.mission.items import MISSION_DENIED
from offboard.core.safety import Severity
from offboard.daemon.links import GcsLink, Refused
from offboard.mavlink.messages import CommandAck, CommandInt, CommandLong, Peer
from offboard.mavlink.messages.enums import MAV_RESULT_DENIED, command_name
from offboard.mavlink.messages.mission import (
    AckOut,
    ClearAllIn,
    CountIn,
    ItemIn,
    SetCurrentIn,
)
from offboard.mavlink.messages.param import ParamSet

_LOG = logging.getLogger("offboard.daemon.refusals")

TEXT_BURST = 8
"""Refusal STATUSTEXTs (and log lines) about one system id that may go out at once."""
TEXT_PERIOD_S = 1.0
"""Beyond the burst, at most one refusal STATUSTEXT about one system id this often, s."""
TOTAL_BURST = 16
"""Refusal STATUSTEXTs about any system ids that may go out at once."""
TOTAL_PERIOD_S = 0.5
"""Beyond that burst, at most one refusal STATUSTEXT this often, s."""


class TokenBucket:
    """At most ``burst`` at once, then one every ``period_s`` (times: monotonic s)."""

    def __init__(self, burst: int, period_s: float) -> None:
        self.burst = float(burst)
        self.period_s = period_s
        self._tokens = float(burst)
        self._at_s: float | None = None

    def _refill(self, now: float) -> None:
        if self._at_s is not None:
            gained = max(0.0, now - self._at_s) / self.period_s
            self._tokens = min(self.burst, self._tokens + gained)
        self._at_s = now

    def ready(self, now: float) -> bool:
        """Whether one may go now (nothing taken)."""
        self._refill(now)
        return self._tokens >= 1.0

    def take(self, now: float) -> None:
        """One goes now."""
        self._refill(now)
        self._tokens = max(0.0, self._tokens - 1.0)


def describe(refused: Refused) -> str:
    """What was refused, in a few words (``arm/disarm``, ``mission upload``, ``param X``)."""
    value = refused.value
    if isinstance(value, CommandLong | CommandInt):
        name = command_name(value.command).removeprefix("MAV_CMD_")
        return f"command {name}" if name.isdigit() else name
    if isinstance(value, CountIn | ItemIn):
        return "mission upload"
    if isinstance(value, ClearAllIn):
        return "mission clear"
    if isinstance(value, SetCurrentIn):
        return "mission set current"
    if isinstance(value, ParamSet):
        return f"param {value.param_id}"
    return refused.kind.value


class Refusals:
    """Answers refused writes (see the module docstring).

    Args:
        link: the daemon's ids (``system_id``, ``component_id``, ``vehicle_component_id``).
        gcs: the GCS link the refusals go out on.
        param_value: sends the PARAM_VALUE of a refused PARAM_SET as it is (None: no
            parameter service: nothing is sent).
    """

    def __init__(
        self,
        link: LinkConfig,
        gcs: GcsLink,
        param_value: Callable[[ParamSet], None] | None,
    ) -> None:
        self._link = link
        self._gcs = gcs
        self._param_value = param_value
        self._total = TokenBucket(TOTAL_BURST, TOTAL_PERIOD_S)
        self._per_sysid: dict[int, TokenBucket] = {}
        """One bucket per system id (at most 255)."""
        self._unreported = 0
        self.count = 0
        """Writes refused."""

    def _sender(self, target: Peer) -> Peer:
        """Our component the request addressed (ours, or the vehicle's as we present it)."""
        link = self._link
        ours = (link.component_id, link.vehicle_component_id)
        component = target.component_id if target.component_id in ours else link.component_id
        return Peer(link.system_id, component)

    def refuse(self, refused: Refused, now: float) -> None:
        """Answer one refused write (``now``: monotonic s)."""
        self.count += 1
        value = refused.value
        if refused.kind is Kind.COMMAND and isinstance(value, CommandLong | CommandInt):
            sender = self._sender(value.target)
            self._gcs.send(CommandAck(sender, value.source, value.command, MAV_RESULT_DENIED))
        elif refused.kind is Kind.MISSION_WRITE and isinstance(
            value, CountIn | ItemIn | ClearAllIn | SetCurrentIn
        ):
            mission_type = getattr(value, "mission_type", 0)
            if isinstance(value, ItemIn):
                mission_type = value.item.mission_type
            ack = AckOut(value.source, MISSION_DENIED, mission_type, 0)
            self._gcs.send(ack, self._sender(value.target))
        elif isinstance(value, ParamSet) and self._param_value is not None:
            self._param_value(value)
        self._unreported += 1
        system_id = value.source.system_id
        bucket = self._per_sysid.get(system_id)
        if bucket is None:
            bucket = self._per_sysid[system_id] = TokenBucket(TEXT_BURST, TEXT_PERIOD_S)
        if not (bucket.ready(now) and self._total.ready(now)):
            return
        bucket.take(now)
        self._total.take(now)
        _LOG.warning(
            "gcs write refused",
            extra={
                "fields": {
                    "what": describe(refused),
                    "from_sysid": system_id,
                    "from_compid": value.source.component_id,
                    "reason": refused.reason,
                    "refused_since_last": self._unreported,
                    "refused_total": self.count,
                }
            },
        )
        self._unreported = 0
        text = f"Denied {describe(refused)} from sysid {system_id}"
        self._gcs.send_statustext(Severity.WARNING, text)


__all__ = [
    "TEXT_BURST",
    "TEXT_PERIOD_S",
    "TOTAL_BURST",
    "TOTAL_PERIOD_S",
    "Refusals",
    "TokenBucket",
    "describe",
]
