"""The MAVLink mission microservice as a pure state machine (time injected).

Upload (GCS -> us)::

    MISSION_COUNT(n) -> MISSION_REQUEST_INT(0) -> MISSION_ITEM_INT(0) -> ...
    -> MISSION_REQUEST_INT(n-1) -> MISSION_ITEM_INT(n-1) -> MISSION_ACK(result, opaque_id)

* A request not answered within ``item_timeout_s`` is re-sent, up to ``max_retries``
  times; then the upload is cancelled with MAV_MISSION_OPERATION_CANCELLED.
* A repeated MISSION_COUNT from the uploading peer restarts the upload (its first request
  was lost); MISSION_COUNT from another peer during an upload gets MAV_MISSION_DENIED.
* An item already received (``seq`` < expected) is a retransmission: the expected item is
  requested again. An item beyond the expected one ends the upload with
  MAV_MISSION_INVALID_SEQUENCE.
* A bad item or mission ends the upload with the code of :mod:`.items` / :mod:`.validate`.
  MISSION_COUNT 0 clears the mission.
* The mission in force changes only when the last item is accepted and persisted; a
  rejected or cancelled upload leaves it exactly as it was.
* If the final MISSION_ACK is lost the GCS re-sends the last item; the ACK is repeated.

Download (us -> GCS) is served statelessly from the mission in force: MISSION_REQUEST_LIST
-> MISSION_COUNT(n, opaque_id); each MISSION_REQUEST_INT(seq) -> MISSION_ITEM_INT(seq); the
GCS's MISSION_ACK ends it. The deprecated MISSION_REQUEST / MISSION_ITEM (float x/y) are
answered in kind.

Only MAV_MISSION_TYPE_MISSION is stored. A fence or rally download (MISSION_REQUEST_LIST
with mission_type 1 / 2) is answered with MISSION_COUNT 0 of that type: there is none, and
ground stations (MAVSDK) wait for a MISSION_COUNT where the specification allows a
MISSION_ACK. Uploads and clears of fence or rally points, and anything for another type, are
answered with MISSION_ACK MAV_MISSION_UNSUPPORTED; MISSION_CLEAR_ALL with
MAV_MISSION_TYPE_ALL clears the mission.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from offboard.core.mission.items import (
    MISSION_ACCEPTED,
    MISSION_DENIED,
    MISSION_INVALID_SEQUENCE,
    MISSION_NO_SPACE,
    MISSION_OPERATION_CANCELLED,
    MISSION_TYPE_ALL,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MISSION_UNSUPPORTED,
    RawItem,
    mission_result_name,
)
from offboard.core.mission.validate import EMPTY_MISSION, Mission
from offboard.errors import MissionError
from offboard.mavlink.messages.enums import STATUSTEXT_MAX_CHARS as STATUSTEXT_CHARS
from offboard.mavlink.messages.mission import (
    SEVERITY_ERROR,
    SEVERITY_INFO,
    SEVERITY_WARNING,
    AckIn,
    AckOut,
    ClearAllIn,
    CountIn,
    CountOut,
    Incoming,
    ItemIn,
    ItemOut,
    Outgoing,
    Peer,
    RequestIn,
    RequestListIn,
    RequestOut,
    StatusTextOut,
)

Validator = Callable[[Sequence[RawItem]], Mission]
"""Turns a complete list of raw items into a Mission or raises MissionError."""
ItemChecker = Callable[[RawItem], None]
"""Checks one item as it arrives (raises MissionError), so a bad item is refused at once."""
Committer = Callable[[Mission], None]
"""Makes a mission the one in force (persists it); raises MissionError if it cannot."""


@dataclass(frozen=True)
class TransferSettings:
    """Limits and timing of transfers.

    Attributes:
        max_items: MISSION_COUNT above this gets MAV_MISSION_NO_SPACE.
        item_timeout_s: time to wait for a requested item before re-requesting it, s.
        max_retries: re-requests of one item before the upload is cancelled.
    """

    max_items: int = 256
    item_timeout_s: float = 1.5
    max_retries: int = 5


@dataclass(frozen=True)
class _Upload:
    peer: Peer
    count: int
    received: tuple[RawItem, ...]
    requested_at_s: float
    retries: int


@dataclass(frozen=True)
class _Finished:
    """The last completed upload, to repeat its ACK if the GCS re-sends the last item."""

    peer: Peer
    last_seq: int
    result: int
    opaque_id: int


def _text(severity: int, text: str) -> StatusTextOut:
    return StatusTextOut(severity, text[:STATUSTEXT_CHARS])


def rejection_text(err: MissionError) -> StatusTextOut:
    """The STATUSTEXT of a refused upload: ``Rejected item 3: REASON``, or the reason alone
    (``item 3: REASON``) where the whole would not fit in one STATUSTEXT."""
    text = f"Rejected {err}"
    return _text(SEVERITY_ERROR, text if len(text) <= STATUSTEXT_CHARS else str(err))


class MissionProtocol:
    """The transfer state machine. Feed it :mod:`.messages` values; it returns replies.

    Args:
        settings: limits and timing.
        validate: builds a Mission from complete raw items (raises MissionError).
        commit: makes an accepted mission the one in force (persists it first).
        mission: the mission in force at start (e.g. restored from disk).
        check_item: checks each item on arrival (the whole mission is still validated).
    """

    def __init__(
        self,
        settings: TransferSettings,
        validate: Validator,
        commit: Committer,
        mission: Mission = EMPTY_MISSION,
        check_item: ItemChecker | None = None,
    ) -> None:
        self._settings = settings
        self._validate = validate
        self._commit = commit
        self._check_item = check_item
        self._mission = mission
        self._upload: _Upload | None = None
        self._finished: _Finished | None = None
        self.retries_sent = 0
        """Total re-sent requests (a figure for tests and telemetry)."""

    @property
    def mission(self) -> Mission:
        """The mission in force."""
        return self._mission

    @property
    def uploading(self) -> bool:
        """Whether an upload is in progress."""
        return self._upload is not None

    def set_mission(self, mission: Mission) -> None:
        """Replace the mission in force from outside a transfer (e.g. a clear via command)."""
        self._mission = mission

    # --------------------------------------------------------------------- entry points
    def handle(self, message: Incoming, now_s: float) -> list[Outgoing]:
        """Process one incoming message at time ``now_s`` (s, any monotonic origin)."""
        if isinstance(message, CountIn):
            return self._on_count(message, now_s)
        if isinstance(message, ItemIn):
            return self._on_item(message, now_s)
        if isinstance(message, RequestIn):
            return self._on_request(message)
        if isinstance(message, RequestListIn):
            return self._on_request_list(message)
        if isinstance(message, AckIn):
            return self._on_ack(message)
        if isinstance(message, ClearAllIn):
            return self._on_clear(message)
        return []

    def poll(self, now_s: float) -> list[Outgoing]:
        """Timeouts: re-send the pending request, or cancel after ``max_retries``."""
        upload = self._upload
        if upload is None or now_s - upload.requested_at_s < self._settings.item_timeout_s:
            return []
        if upload.retries >= self._settings.max_retries:
            self._upload = None
            return [
                self._ack(upload.peer, MISSION_OPERATION_CANCELLED),
                _text(SEVERITY_WARNING, f"Mission upload timed out at item {len(upload.received)}"),
            ]
        self._upload = replace(upload, requested_at_s=now_s, retries=upload.retries + 1)
        self.retries_sent += 1
        return [RequestOut(upload.peer, len(upload.received))]

    # --------------------------------------------------------------------- upload
    def _ack(self, peer: Peer, result: int, mission_type: int = MISSION_TYPE_MISSION) -> AckOut:
        return AckOut(peer, result, mission_type, self._mission.opaque_id)

    def _on_count(self, message: CountIn, now_s: float) -> list[Outgoing]:
        if message.mission_type != MISSION_TYPE_MISSION:
            return [self._ack(message.source, MISSION_UNSUPPORTED, message.mission_type)]
        if self._upload is not None and self._upload.peer != message.source:
            return [self._ack(message.source, MISSION_DENIED)]
        self._upload = None
        if message.count > self._settings.max_items:
            return [
                self._ack(message.source, MISSION_NO_SPACE),
                _text(
                    SEVERITY_ERROR,
                    f"Mission: {message.count} items > limit {self._settings.max_items}",
                ),
            ]
        if message.count == 0:
            return self._finish(message.source, ())
        self._upload = _Upload(message.source, message.count, (), now_s, 0)
        self._finished = None
        return [RequestOut(message.source, 0)]

    def _on_item(self, message: ItemIn, now_s: float) -> list[Outgoing]:
        upload = self._upload
        item = message.item
        if upload is None or upload.peer != message.source:
            done = self._finished
            if done is not None and done.peer == message.source and item.seq == done.last_seq:
                return [AckOut(message.source, done.result, MISSION_TYPE_MISSION, done.opaque_id)]
            return []
        if item.mission_type != MISSION_TYPE_MISSION:
            self._upload = None
            return [self._ack(message.source, MISSION_UNSUPPORTED, item.mission_type)]
        expected = len(upload.received)
        if item.seq < expected:
            self._upload = replace(upload, requested_at_s=now_s)
            return [RequestOut(message.source, expected)]
        if item.seq > expected:
            return self._reject(
                upload,
                MissionError(
                    f"received item {item.seq}, expected {expected}",
                    result=MISSION_INVALID_SEQUENCE,
                    seq=item.seq,
                ),
            )
        if self._check_item is not None:
            try:
                self._check_item(item)
            except MissionError as err:
                return self._reject(upload, err)
        received = (*upload.received, item)
        if len(received) < upload.count:
            self._upload = replace(upload, received=received, requested_at_s=now_s, retries=0)
            return [RequestOut(message.source, len(received))]
        return self._finish(message.source, received)

    def _reject(self, upload: _Upload, err: MissionError) -> list[Outgoing]:
        self._upload = None
        return [
            self._ack(upload.peer, err.result),
            rejection_text(err),
        ]

    def _finish(self, peer: Peer, received: tuple[RawItem, ...]) -> list[Outgoing]:
        self._upload = None
        try:
            mission = self._validate(received) if received else EMPTY_MISSION
            self._commit(mission)
        except MissionError as err:
            self._finished = _Finished(peer, len(received) - 1, err.result, self._mission.opaque_id)
            return [
                self._ack(peer, err.result),
                rejection_text(err),
            ]
        self._mission = mission
        self._finished = _Finished(peer, len(received) - 1, MISSION_ACCEPTED, mission.opaque_id)
        return [
            self._ack(peer, MISSION_ACCEPTED),
            _text(SEVERITY_INFO, f"Mission accepted: {mission.count} items"),
        ]

    def _on_ack(self, message: AckIn) -> list[Outgoing]:
        upload = self._upload
        if upload is not None and upload.peer == message.source:
            self._upload = None
            return [
                _text(
                    SEVERITY_WARNING,
                    f"Mission upload cancelled: {mission_result_name(message.result)}",
                )
            ]
        return []

    # --------------------------------------------------------------------- download
    def _on_request_list(self, message: RequestListIn) -> list[Outgoing]:
        if message.mission_type in (MISSION_TYPE_FENCE, MISSION_TYPE_RALLY):
            return [CountOut(message.source, 0, message.mission_type, 0)]
        if message.mission_type != MISSION_TYPE_MISSION:
            return [self._ack(message.source, MISSION_UNSUPPORTED, message.mission_type)]
        mission = self._mission
        return [CountOut(message.source, mission.count, MISSION_TYPE_MISSION, mission.opaque_id)]

    def _on_request(self, message: RequestIn) -> list[Outgoing]:
        if message.mission_type != MISSION_TYPE_MISSION:
            return [self._ack(message.source, MISSION_UNSUPPORTED, message.mission_type)]
        upload = self._upload
        if upload is not None and upload.peer == message.source:
            return []
        raw = self._mission.raw
        if not 0 <= message.seq < len(raw):
            return [self._ack(message.source, MISSION_INVALID_SEQUENCE)]
        return [ItemOut(message.source, raw[message.seq], message.is_int)]

    # --------------------------------------------------------------------- clear
    def _on_clear(self, message: ClearAllIn) -> list[Outgoing]:
        if message.mission_type not in (MISSION_TYPE_MISSION, MISSION_TYPE_ALL):
            return [self._ack(message.source, MISSION_UNSUPPORTED, message.mission_type)]
        if self._upload is not None and self._upload.peer != message.source:
            return [self._ack(message.source, MISSION_DENIED, message.mission_type)]
        self._upload = None
        try:
            self._commit(EMPTY_MISSION)
        except MissionError as err:
            return [self._ack(message.source, err.result, message.mission_type)]
        self._mission = EMPTY_MISSION
        return [
            self._ack(message.source, MISSION_ACCEPTED, message.mission_type),
            _text(SEVERITY_INFO, "Mission cleared"),
        ]
