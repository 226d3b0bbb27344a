"""Answers to the ground-station writes the authorisation policy refused.

:meth:`offboard.daemon.links.GcsLink.receive` hands the daemon each refused write as a
:class:`~offboard.daemon.links.Refused` (:mod:`offboard.core.authority` decides); here each
one gets its protocol's refusal, to the sender only (the link routes a reply by its target):

* a command: COMMAND_ACK MAV_RESULT_DENIED;
* a mission write (MISSION_COUNT, MISSION_ITEM(_INT), MISSION_CLEAR_ALL, MISSION_SET_CURRENT):
  MISSION_ACK MAV_MISSION_DENIED;
* a PARAM_SET: the parameter's PARAM_VALUE as it is (the protocol's "not changed").

and every ground station gets a STATUSTEXT naming the sender's system id, at most one every
:data:`TEXT_PERIOD_S` (a flood of refused writes cannot flood the operator), as the log gets
one line (with the number refused since the last one). The text is not replayed to ground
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

TEXT_PERIOD_S = 1.0
"""At most one refusal STATUSTEXT (and one log line) this often, s."""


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
        self._next_text_s = 0.0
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
        if now < self._next_text_s:
            return
        self._next_text_s = now + TEXT_PERIOD_S
        system_id = value.source.system_id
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


__all__ = ["TEXT_PERIOD_S", "Refusals", "describe"]
