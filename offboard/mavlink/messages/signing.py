"""SETUP_SIGNING (#256): a ground station gives a link a new MAVLink 2 signing key."""

from __future__ import annotations

from dataclasses import dataclass

from offboard.mavlink.messages.peer import Peer

MSG_ID_SETUP_SIGNING = 256
SIGNING_KEY_BYTES = 32


@dataclass(frozen=True)
class SetupSigning:
    """SETUP_SIGNING as received.

    Attributes:
        source, target: the sender and the addressed component.
        secret_key: the new 32-byte key (all zero: "disable signing" in the MAVLink spec).
        initial_timestamp: the signing timestamp to start from (10 us units since 2015).
        signed: whether the frame was signed with the link's current key and fresh
            (:func:`offboard.mavlink.codec.is_signed`).
    """

    source: Peer
    target: Peer
    secret_key: bytes
    initial_timestamp: int
    signed: bool

    @property
    def disables(self) -> bool:
        """Whether this asks to turn signing off (an all-zero key)."""
        return not any(self.secret_key)

    def __repr__(self) -> str:
        """Never the key itself (logs, test failures)."""
        return (
            f"SetupSigning(source={self.source}, target={self.target}, secret_key=<hidden>, "
            f"initial_timestamp={self.initial_timestamp}, signed={self.signed})"
        )


__all__ = ["MSG_ID_SETUP_SIGNING", "SIGNING_KEY_BYTES", "SetupSigning"]
