"""Who may command the daemon on its GCS link: a pure policy, no sockets.

Every ground-station message the daemon decodes is one :class:`Kind`. Reads (telemetry is
sent to anyone anyway) are open to anyone: parameter reads, mission downloads, requests for
identity or map messages. Everything that changes what the vehicle does or how the link
behaves is a write, taken only from an *authorised* sender:

* mission uploads, clears and MISSION_SET_CURRENT;
* every COMMAND_LONG / COMMAND_INT that is not one of the read requests of
  :data:`READ_COMMANDS` (arm, disarm, land, mission start, hold, MAV_CMD_DO_SET_MODE, and
  MAV_CMD_SET_MESSAGE_INTERVAL: the stream rates are the link's, one GCS must not starve
  another; unknown commands are writes too);
* PARAM_SET;
* SETUP_SIGNING.

A sender is authorised when its system id is one of the configured ones
(``link.gcs_allowed_sysids``) and, when MAVLink 2 signing is on for the link, its message
was signed. A system id is a claim, not a proof: without signing, the list keeps a viewer,
a second ground station or a misconfigured tool from commanding, not a deliberate attacker
on the network, who can claim an authorised id (see the README's threat model).
"""

from __future__ import annotations

import enum
from collections.abc import Collection
from dataclasses import dataclass

from offboard.mavlink.messages import CommandInt, CommandLong
from offboard.mavlink.messages.mission import (
    AckIn,
    ClearAllIn,
    CountIn,
    ItemIn,
    RequestIn,
    RequestListIn,
    SetCurrentIn,
)
from offboard.mavlink.messages.param import ParamRequestList, ParamRequestRead, ParamSet

DEFAULT_ALLOWED_SYSIDS = (255, 245)
"""QGroundControl, MAVProxy and ``offboard mission`` (255), MAVSDK (245)."""

MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_PROTOCOL_VERSION = 519
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
READ_COMMANDS = frozenset(
    {
        MAV_CMD_GET_HOME_POSITION,
        MAV_CMD_REQUEST_MESSAGE,
        MAV_CMD_REQUEST_PROTOCOL_VERSION,
        MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    }
)
"""Commands that only ask for a message (answered to the asker): open to anyone."""


class Kind(enum.Enum):
    """What a ground-station message asks of the daemon."""

    READ = "read"
    """Parameter reads, mission downloads, message requests: open to anyone."""
    MISSION_WRITE = "mission"
    """MISSION_COUNT / MISSION_ITEM(_INT) (an upload), MISSION_CLEAR_ALL, MISSION_SET_CURRENT."""
    COMMAND = "command"
    """A COMMAND_LONG / COMMAND_INT other than a read request."""
    PARAM_WRITE = "param"
    """PARAM_SET."""
    SETUP_SIGNING = "signing"
    """SETUP_SIGNING (a new key for the link)."""


GcsValue = (
    CommandLong
    | CommandInt
    | CountIn
    | ItemIn
    | RequestIn
    | RequestListIn
    | AckIn
    | ClearAllIn
    | SetCurrentIn
    | ParamRequestRead
    | ParamRequestList
    | ParamSet
)
"""The typed ground-station messages the daemon decodes."""


def kind_of(value: GcsValue) -> Kind:
    """The :class:`Kind` of a decoded ground-station message.

    A MISSION_ACK is a read: it ends the sender's own download, or cancels the sender's own
    upload (the mission protocol matches it to its sender's transaction).
    """
    if isinstance(value, CommandLong | CommandInt):
        return Kind.READ if value.command in READ_COMMANDS else Kind.COMMAND
    if isinstance(value, CountIn | ItemIn | ClearAllIn | SetCurrentIn):
        return Kind.MISSION_WRITE
    if isinstance(value, ParamSet):
        return Kind.PARAM_WRITE
    return Kind.READ


@dataclass(frozen=True)
class Decision:
    """The policy's answer to one message.

    Attributes:
        allowed: whether the message may reach the daemon's handlers.
        reason: why it was refused (short, for a STATUSTEXT and the log); "" when allowed.
    """

    allowed: bool
    reason: str = ""


ALLOWED = Decision(True)


@dataclass(frozen=True)
class GcsAuthority:
    """The GCS link's authorisation policy.

    Attributes:
        allowed_sysids: system ids that may command (1..255); empty: anyone may (the
            explicit ``anyone`` setting, for a closed bench network only).
        signing_on: MAVLink 2 signing is on for the link: only signed messages from an
            allowed system id are authorised.
    """

    allowed_sysids: frozenset[int]
    signing_on: bool = False

    @classmethod
    def of(cls, allowed_sysids: Collection[int], signing_on: bool = False) -> GcsAuthority:
        """The policy for ``allowed_sysids`` (empty: anyone)."""
        return cls(frozenset(int(s) for s in allowed_sysids), signing_on)

    def trusts(self, system_id: int, signed: bool) -> bool:
        """Whether a sender with ``system_id`` (whose message was ``signed`` or not) is
        authorised: may write, and keeps its place in the link's peer table."""
        if self.signing_on and not signed:
            return False
        return not self.allowed_sysids or system_id in self.allowed_sysids

    def decide(self, system_id: int, signed: bool, kind: Kind) -> Decision:
        """Whether a message of ``kind`` from ``system_id`` (``signed`` or not) is taken."""
        if kind is Kind.READ or self.trusts(system_id, signed):
            return ALLOWED
        if self.signing_on and not signed and system_id in self.allowed_sysids:
            return Decision(False, f"{kind.value} from sysid {system_id}: unsigned")
        return Decision(False, f"{kind.value} from sysid {system_id}: not authorised")


__all__ = [
    "ALLOWED",
    "DEFAULT_ALLOWED_SYSIDS",
    "READ_COMMANDS",
    "Decision",
    "GcsAuthority",
    "GcsValue",
    "Kind",
    "kind_of",
]
