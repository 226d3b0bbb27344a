"""The mission microservice, named from the daemon's side: ``...In`` a GCS sends to the
daemon, ``...Out`` the daemon sends to a GCS.

The pure mission core (:mod:`offboard.core.mission.protocol`, ``service``) consumes and
produces only these values; :mod:`offboard.mavlink.codec` maps them to and from MAVLink. An
incoming value names its ``source`` (the GCS) and the ``target`` it addressed; an outgoing
one names its ``target`` and goes out with the ids the endpoint chooses.
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.core.mission.items import MISSION_TYPE_MISSION, RawItem
from offboard.mavlink.messages.enums import (
    MAV_SEVERITY_ERROR,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_NOTICE,
    MAV_SEVERITY_WARNING,
)
from offboard.mavlink.messages.peer import BROADCAST, Peer


# ----------------------------------------------------------------------------- incoming
@dataclass(frozen=True)
class CountIn:
    """MISSION_COUNT from a GCS: starts an upload of ``count`` items."""

    source: Peer
    count: int
    mission_type: int = MISSION_TYPE_MISSION
    target: Peer = BROADCAST


@dataclass(frozen=True)
class ItemIn:
    """MISSION_ITEM_INT (``is_int``) or the deprecated float MISSION_ITEM, as a raw item."""

    source: Peer
    item: RawItem
    is_int: bool = True
    target: Peer = BROADCAST


@dataclass(frozen=True)
class RequestIn:
    """MISSION_REQUEST_INT (``is_int``) or the deprecated MISSION_REQUEST for item ``seq``."""

    source: Peer
    seq: int
    mission_type: int = MISSION_TYPE_MISSION
    is_int: bool = True
    target: Peer = BROADCAST


@dataclass(frozen=True)
class RequestListIn:
    """MISSION_REQUEST_LIST: starts a download."""

    source: Peer
    mission_type: int = MISSION_TYPE_MISSION
    target: Peer = BROADCAST


@dataclass(frozen=True)
class AckIn:
    """MISSION_ACK from a GCS (ends a download, or cancels an upload when not accepted)."""

    source: Peer
    result: int
    mission_type: int = MISSION_TYPE_MISSION
    target: Peer = BROADCAST


@dataclass(frozen=True)
class ClearAllIn:
    """MISSION_CLEAR_ALL."""

    source: Peer
    mission_type: int = MISSION_TYPE_MISSION
    target: Peer = BROADCAST


@dataclass(frozen=True)
class SetCurrentIn:
    """MISSION_SET_CURRENT."""

    source: Peer
    seq: int
    target: Peer = BROADCAST


Incoming = CountIn | ItemIn | RequestIn | RequestListIn | AckIn | ClearAllIn | SetCurrentIn


# ----------------------------------------------------------------------------- outgoing
@dataclass(frozen=True)
class CountOut:
    """MISSION_COUNT answering a download (``opaque_id``: the mission's id)."""

    target: Peer
    count: int
    mission_type: int
    opaque_id: int


@dataclass(frozen=True)
class RequestOut:
    """MISSION_REQUEST_INT for item ``seq`` of an upload."""

    target: Peer
    seq: int
    mission_type: int = MISSION_TYPE_MISSION


@dataclass(frozen=True)
class ItemOut:
    """An item of a download, as MISSION_ITEM_INT (``is_int``) or MISSION_ITEM."""

    target: Peer
    item: RawItem
    is_int: bool = True


@dataclass(frozen=True)
class AckOut:
    """MISSION_ACK with a MAV_MISSION_RESULT (``opaque_id`` of the mission after it)."""

    target: Peer
    result: int
    mission_type: int
    opaque_id: int


@dataclass(frozen=True)
class CurrentOut:
    """MISSION_CURRENT: current item, total (65535: no mission), state, mode, mission id."""

    seq: int
    total: int
    mission_state: int
    mission_mode: int
    mission_id: int


@dataclass(frozen=True)
class ReachedOut:
    """MISSION_ITEM_REACHED for item ``seq``."""

    seq: int


@dataclass(frozen=True)
class StatusTextOut:
    """STATUSTEXT: MAV_SEVERITY and at most 50 characters of text."""

    severity: int
    text: str


Outgoing = CountOut | RequestOut | ItemOut | AckOut | CurrentOut | ReachedOut | StatusTextOut

SEVERITY_ERROR = MAV_SEVERITY_ERROR
SEVERITY_WARNING = MAV_SEVERITY_WARNING
SEVERITY_NOTICE = MAV_SEVERITY_NOTICE
SEVERITY_INFO = MAV_SEVERITY_INFO

__all__ = [
    "SEVERITY_ERROR",
    "SEVERITY_INFO",
    "SEVERITY_NOTICE",
    "SEVERITY_WARNING",
    "AckIn",
    "AckOut",
    "ClearAllIn",
    "CountIn",
    "CountOut",
    "CurrentOut",
    "Incoming",
    "ItemIn",
    "ItemOut",
    "Outgoing",
    "Peer",
    "ReachedOut",
    "RequestIn",
    "RequestListIn",
    "RequestOut",
    "SetCurrentIn",
    "StatusTextOut",
]
