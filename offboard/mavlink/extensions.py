"""MAVLink 2 extension fields that the installed pymavlink dialect does not define yet.

The mission protocol's plan ids (``opaque_id`` of MISSION_COUNT and MISSION_ACK,
``mission_id`` / ``fence_id`` / ``rally_points_id`` of MISSION_CURRENT) are MAVLink 2
extensions newer than pymavlink 2.4.50's common dialect. Extensions follow the base fields on
the wire in declaration order and do not enter the CRC extra, so a message can carry them
appended: a receiver that knows the fields reads them, an older one ignores the bytes
(pymavlink truncates a payload longer than it knows). :func:`with_extensions` does the
appending on send and :func:`read_extensions` reads them back on receive.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

EXTENSIONS: dict[str, tuple[tuple[str, str], ...]] = {
    "MISSION_COUNT": (("opaque_id", "I"),),
    "MISSION_ACK": (("opaque_id", "I"),),
    "MISSION_CURRENT": (("mission_id", "I"), ("fence_id", "I"), ("rally_points_id", "I")),
}
"""Per message: the extension fields past the dialect's, in wire order (struct codes)."""


class ExtendedMessage:
    """A pymavlink message plus extension fields its dialect lacks, packed after its own.

    Behaves like the message for reading (attributes are the message's, the extension fields
    too) and packs with the message's CRC extra.
    """

    def __init__(self, msg: Any, extra: Sequence[tuple[str, str, int]]):
        self._msg = msg
        self._extra = tuple(extra)
        for name, _, value in self._extra:
            setattr(msg, name, value)

    def pack(self, mav: Any) -> bytes:
        """The MAVLink 2 frame, sequence numbered and signed by ``mav`` like any message."""
        msg = self._msg
        payload = msg.unpacker.pack(*(getattr(msg, f) for f in msg.ordered_fieldnames))
        codes = "".join(code for _, code, _ in self._extra)
        payload += struct.pack("<" + codes, *(value for _, _, value in self._extra))
        frame: bytes = msg._pack(mav, msg.crc_extra, payload)
        return frame

    def __getattr__(self, name: str) -> Any:
        return getattr(self._msg, name)


def with_extensions(msg: Any, **values: int) -> Any:
    """``msg`` carrying the named extension fields (0 for any of its extensions not given).

    Fields the dialect already defines are set on the message itself.
    """
    known = [(name, code) for name, code in EXTENSIONS.get(msg.get_type(), ())]
    missing = [(name, code) for name, code in known if name not in msg.fieldnames]
    for name, value in values.items():
        if name in msg.fieldnames:
            setattr(msg, name, value)
    if not missing:
        return msg
    return ExtendedMessage(msg, [(name, code, int(values.get(name, 0))) for name, code in missing])


def read_extensions(msg: Any) -> dict[str, int]:
    """The extension fields of a received message that its dialect does not know (0 when the
    sender left them out or truncated them as trailing zeros)."""
    fields = [(n, c) for n, c in EXTENSIONS.get(msg.get_type(), ()) if n not in msg.fieldnames]
    if not fields:
        return {n: int(getattr(msg, n)) for n, _ in EXTENSIONS.get(msg.get_type(), ())}
    frame = bytes(msg.get_msgbuf())
    if not frame or frame[0] != 0xFD:  # MAVLink 1 carries no extensions
        return {n: 0 for n, _ in fields}
    payload_len = frame[1]
    payload = frame[10 : 10 + payload_len]
    known = msg.unpacker.size
    tail_format = "<" + "".join(c for _, c in fields)
    tail = payload[known:].ljust(struct.calcsize(tail_format), b"\0")
    values = struct.unpack(tail_format, tail[: struct.calcsize(tail_format)])
    return {name: int(v) for (name, _), v in zip(fields, values, strict=True)}
