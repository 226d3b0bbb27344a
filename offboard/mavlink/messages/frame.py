"""What a datagram holds besides typed messages: bad bytes, untyped messages, raw frames."""

from __future__ import annotations

from dataclasses import dataclass

from offboard.mavlink.messages.peer import Peer


@dataclass(frozen=True)
class BadFrame:
    """Bytes that did not decode to a valid message (prefix, CRC, length, unknown id, or a
    field the codec refused)."""

    reason: str


@dataclass(frozen=True)
class OtherMessage:
    """A valid message of a type the receiver does not type."""

    source: Peer
    message_id: int


@dataclass(frozen=True)
class RawFrame:
    """A received frame kept as bytes, to be relayed unchanged (its own header ids).

    Attributes:
        message_id: the MAVLink message id.
        data: the whole frame as received.
    """

    message_id: int
    data: bytes


__all__ = ["BadFrame", "OtherMessage", "RawFrame"]
