"""MAVLink 2 message signing: sign outgoing frames, verify incoming ones, refuse replays.

Pure: frame bytes, a key and a time (the caller's clock, in signing units) in, a frame or a
verdict out. The endpoints (:mod:`offboard.io.udp`, :mod:`offboard.io.stream`) apply it at the
link boundary through :mod:`offboard.io.link_signing`; the key file and the persisted
timestamps are :mod:`offboard.io.signing_store`.

The MAVLink 2 signature (https://mavlink.io/en/guide/message_signing.html) is 13 bytes after
the CRC: ``link_id`` (1), ``timestamp`` (6, little-endian, units of 10 us since
2015-01-01 00:00 UTC) and the first 6 bytes of ``SHA-256(key + header + payload + CRC +
link_id + timestamp)``; the frame's incompat flag 0x01 says it is there.

Verification (:meth:`LinkSigning.check`), in this order:

1. an unsigned frame (MAVLink 1, or MAVLink 2 without the flag) is :attr:`Verdict.UNSIGNED`,
   or :attr:`Verdict.ALLOWED_UNSIGNED` when its message id is on the link's allow-list;
2. a signature that does not match the key is :attr:`Verdict.BAD_SIGNATURE` (checked before
   the timestamp, so a forged frame cannot move a stream's timestamp, unlike pymavlink's
   ``check_signature``);
3. a timestamp not newer than the last accepted one of its stream (link id, system id,
   component id), or, for a stream not heard yet, more than :data:`REPLAY_WINDOW` (one
   minute, the MAVLink rule) behind our own timestamp, is :attr:`Verdict.REPLAYED`;
4. otherwise :attr:`Verdict.SIGNED`: the stream's timestamp advances, and ours is kept at
   least as new as any accepted one.

Signing (:meth:`LinkSigning.sign`) works on any packed MAVLink 2 frame, a pymavlink one, a
hand-built one (ESC_STATUS, the standard modes) or a relayed one (its old signature is
dropped): the incompat flag is set and the CRC corrected for it without knowing the message's
CRC extra (the X.25 CRC is affine in its input, so flipping one bit changes it by a constant
of the length: :func:`_flag_crc_delta`). Our timestamp is the clock's, or one more than the
last one used when the clock lags (a companion computer without a real-time clock): it never
goes backwards.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from enum import Enum
from functools import cache

KEY_BYTES = 32
"""A MAVLink 2 secret key is 32 bytes."""
SIGNATURE_BYTES = 13
"""link_id (1) + timestamp (6) + signature (6)."""
UNITS_PER_S = 100_000
"""Signing timestamps count 10 us units."""
EPOCH_2015_UNIX_S = 1_420_070_400
"""2015-01-01 00:00:00 UTC, the signing timestamps' origin, in Unix seconds."""
REPLAY_WINDOW = 60 * UNITS_PER_S
"""A new stream's first timestamp may be at most this far behind ours (one minute)."""
MAX_TIMESTAMP = 2**48 - 1
"""Timestamps are 48-bit."""

_STX_V1 = 0xFE
_STX_V2 = 0xFD
_IFLAG_SIGNED = 0x01
_V2_HEADER_BYTES = 10
_CRC_BYTES = 2

ALLOWABLE_UNSIGNED: Mapping[str, int] = {
    "RADIO_STATUS": 109,
    "RADIO": 166,
    "ADSB_VEHICLE": 246,
}
"""The messages a link may accept unsigned while signing is on, by name: those injected by
radios and traffic receivers that cannot sign, and that the daemon never acts on. HEARTBEAT,
state, commands, missions and parameters are never among them (a HEARTBEAT carries the
armed state and the autopilot type the daemon adapts to)."""

DEFAULT_ALLOW_UNSIGNED = ("RADIO_STATUS",)
"""The default allow-list (a SiK radio's link quality report, sysid 51, unsigned)."""


class Verdict(Enum):
    """What :meth:`LinkSigning.check` made of a received frame."""

    SIGNED = "signed"
    ALLOWED_UNSIGNED = "allowed_unsigned"
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad_signature"
    REPLAYED = "replayed"

    @property
    def accepted(self) -> bool:
        """Whether the frame may go on to the application."""
        return self in (Verdict.SIGNED, Verdict.ALLOWED_UNSIGNED)


StreamKey = tuple[int, int, int]
"""A signing stream: (link id, system id, component id) of the sender."""


@dataclass(frozen=True)
class SigningState:
    """What survives a restart: our last timestamp and each stream's last accepted one.

    Attributes:
        timestamp: our signing timestamp (10 us units since 2015), the newest used or seen.
        streams: per stream (link id, system id, component id), its last accepted timestamp.
    """

    timestamp: int
    streams: Mapping[StreamKey, int]


def timestamp_of_unix_ns(unix_ns: int) -> int:
    """A Unix time (ns) as a signing timestamp (10 us units since 2015; 0 before 2015)."""
    return max(0, unix_ns // 10_000 - EPOCH_2015_UNIX_S * UNITS_PER_S)


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key of a passphrase: SHA-256 of its UTF-8 bytes (as MAVProxy's
    ``signing setup PASSPHRASE`` and QGroundControl derive theirs)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def message_id(frame: bytes) -> int:
    """The message id of a MAVLink 1 or 2 frame (-1: too short to tell)."""
    if len(frame) >= _V2_HEADER_BYTES and frame[0] == _STX_V2:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    if len(frame) >= 6 and frame[0] == _STX_V1:
        return frame[5]
    return -1


def is_signed_frame(frame: bytes) -> bool:
    """Whether a frame carries a signature (MAVLink 2 with incompat flag 0x01)."""
    return len(frame) > 2 and frame[0] == _STX_V2 and bool(frame[2] & _IFLAG_SIGNED)


def _x25(data: bytes) -> int:
    """The MAVLink X.25 CRC (CRC-16/MCRF4XX) of ``data``."""
    crc = 0xFFFF
    for byte in data:
        tmp = byte ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@cache
def _flag_crc_delta(crc_length: int) -> int:
    """How the CRC of a MAVLink 2 frame changes when its incompat flag 0x01 is set.

    The CRC runs over ``crc_length`` bytes (header after the start byte, payload, CRC extra);
    the flag is the second of them. The X.25 CRC is affine: crc(a ^ b) = crc(a) ^ crc(b) ^
    crc(0), so the change is crc(flag alone) ^ crc(zeros), whatever the other bytes are.
    """
    zeros = bytes(crc_length)
    flag = bytearray(zeros)
    flag[1] = _IFLAG_SIGNED
    return _x25(bytes(flag)) ^ _x25(zeros)


def _signature(key: bytes, signed_part: bytes) -> bytes:
    return hashlib.sha256(key + signed_part).digest()[:6]


class LinkSigning:
    """The signing state of one link: the key, our link id and timestamp, and each stream's
    last accepted timestamp.

    Args:
        key: the 32-byte secret key.
        link_id: the link id we sign with (0..255).
        allow_unsigned: message ids accepted unsigned.
        state: the persisted state to resume from (None: a first start).
        restart_margin: added to a persisted timestamp of ours on resume, in signing units
            (covers what was sent after the last save when the clock lags).

    Raises:
        ValueError: the key is not 32 bytes or the link id not 0..255.
    """

    def __init__(
        self,
        key: bytes,
        link_id: int = 0,
        allow_unsigned: Collection[int] = (),
        state: SigningState | None = None,
        restart_margin: int = UNITS_PER_S,
    ) -> None:
        if not 0 <= link_id <= 255:
            raise ValueError(f"link id {link_id} is not 0..255")
        self._key = _checked_key(key)
        self.link_id = link_id
        self.allow_unsigned = frozenset(allow_unsigned)
        self._timestamp = 0
        self._streams: dict[StreamKey, int] = {}
        if state is not None:
            self._timestamp = min(MAX_TIMESTAMP, state.timestamp + restart_margin)
            self._streams = dict(state.streams)
        self.changed = state is None
        """Whether the state changed since :meth:`state` was last taken (for a saver)."""

    @property
    def key(self) -> bytes:
        """The secret key in force."""
        return self._key

    @property
    def timestamp(self) -> int:
        """Our current signing timestamp (the newest used or accepted)."""
        return self._timestamp

    def set_key(self, key: bytes, initial_timestamp: int = 0) -> None:
        """Replace the key (SETUP_SIGNING); our timestamp is at least ``initial_timestamp``.

        Raises:
            ValueError: the key is not 32 bytes.
        """
        self._key = _checked_key(key)
        self._timestamp = max(self._timestamp, min(initial_timestamp, MAX_TIMESTAMP))
        self.changed = True

    def state(self) -> SigningState:
        """The state to persist (and mark it saved)."""
        self.changed = False
        return SigningState(self._timestamp, dict(self._streams))

    def check(self, frame: bytes, now: int) -> Verdict:
        """Verify a received frame (``now``: the clock as a signing timestamp)."""
        if not is_signed_frame(frame):
            allowed = message_id(frame) in self.allow_unsigned
            return Verdict.ALLOWED_UNSIGNED if allowed else Verdict.UNSIGNED
        if len(frame) != _V2_HEADER_BYTES + frame[1] + _CRC_BYTES + SIGNATURE_BYTES:
            return Verdict.BAD_SIGNATURE
        if not hmac.compare_digest(_signature(self._key, frame[:-6]), frame[-6:]):
            return Verdict.BAD_SIGNATURE
        stamp = int.from_bytes(frame[-12:-6], "little")
        stream = (frame[-13], frame[5], frame[6])
        last = self._streams.get(stream)
        if last is not None:
            if stamp <= last:
                return Verdict.REPLAYED
        elif stamp + REPLAY_WINDOW < max(self._timestamp, now):
            return Verdict.REPLAYED
        self._streams[stream] = stamp
        if stamp > self._timestamp:
            self._timestamp = stamp
        self.changed = True
        return Verdict.SIGNED

    def sign(self, frame: bytes, now: int) -> bytes | None:
        """``frame`` (a packed MAVLink 2 frame, signed or not) signed with our key, link id
        and next timestamp (``now``: the clock as a signing timestamp).

        Returns:
            None for a frame that cannot be signed (MAVLink 1, or malformed).
        """
        if len(frame) < _V2_HEADER_BYTES + _CRC_BYTES or frame[0] != _STX_V2:
            return None
        length = _V2_HEADER_BYTES + frame[1] + _CRC_BYTES
        if frame[2] & _IFLAG_SIGNED:
            if len(frame) != length + SIGNATURE_BYTES:
                return None
            body = bytearray(frame[:length])
        else:
            if len(frame) != length:
                return None
            body = bytearray(frame)
            body[2] |= _IFLAG_SIGNED
            (crc,) = struct.unpack_from("<H", body, length - _CRC_BYTES)
            crc ^= _flag_crc_delta(length - _CRC_BYTES)
            struct.pack_into("<H", body, length - _CRC_BYTES, crc)
        stamp = max(self._timestamp + 1, min(now, MAX_TIMESTAMP))
        self._timestamp = stamp
        self.changed = True
        body.append(self.link_id)
        body += stamp.to_bytes(6, "little")
        body += _signature(self._key, bytes(body))
        return bytes(body)


def _checked_key(key: bytes) -> bytes:
    if len(key) != KEY_BYTES:
        raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
    return bytes(key)


__all__ = [
    "ALLOWABLE_UNSIGNED",
    "DEFAULT_ALLOW_UNSIGNED",
    "KEY_BYTES",
    "MAX_TIMESTAMP",
    "REPLAY_WINDOW",
    "SIGNATURE_BYTES",
    "UNITS_PER_S",
    "LinkSigning",
    "SigningState",
    "StreamKey",
    "Verdict",
    "is_signed_frame",
    "key_from_passphrase",
    "message_id",
    "timestamp_of_unix_ns",
]
