"""Signing at the endpoint boundary: what a UDP or stream endpoint does with its key.

:func:`admit` filters the messages parsed from one read: with signing on, only those signed
with the link's key and fresh (:meth:`offboard.mavlink.signing.LinkSigning.check`), or on its
allow-list, go on, each refusal counted in :class:`~offboard.io.counters.LinkCounters`
(``rx_unsigned``, ``rx_bad_signature``, ``rx_replayed``); the accepted signed ones are marked
(:func:`offboard.mavlink.codec.is_signed`). :func:`sign_out` signs a packed frame before it is
sent. Both read the wall clock (``time.time_ns``) once per call, as signing timestamps.

Cost: one SHA-256 of at most 300 bytes per received or sent frame (about 1 us).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from offboard.io.counters import LinkCounters
from offboard.mavlink.codec import MavlinkMessage, frame_of, mark_signed
from offboard.mavlink.signing import LinkSigning, Verdict, timestamp_of_unix_ns


def admit(
    signing: LinkSigning,
    messages: Sequence[MavlinkMessage],
    counters: LinkCounters,
    now_ns: int | None = None,
) -> list[MavlinkMessage]:
    """The messages of one read that signing lets through, in order.

    Args:
        signing: the link's signing state (it learns each stream's timestamp).
        messages: what the parser found.
        counters: the endpoint's counters (refusals and allowed unsigned frames counted).
        now_ns: the wall clock, ``time.time_ns`` (None: read it now).
    """
    now = timestamp_of_unix_ns(time.time_ns() if now_ns is None else now_ns)
    out: list[MavlinkMessage] = []
    for msg in messages:
        frame = frame_of(msg)
        verdict = signing.check(frame, now)
        if verdict is Verdict.SIGNED:
            mark_signed(msg, frame[-13])
            out.append(msg)
        elif verdict is Verdict.ALLOWED_UNSIGNED:
            counters.rx_allowed_unsigned += 1
            out.append(msg)
        elif verdict is Verdict.UNSIGNED:
            counters.rx_unsigned += 1
        elif verdict is Verdict.BAD_SIGNATURE:
            counters.rx_bad_signature += 1
        else:
            counters.rx_replayed += 1
    return out


def sign_out(signing: LinkSigning, frame: bytes, counters: LinkCounters) -> bytes | None:
    """``frame`` signed for sending; None (counted in ``tx_unsigned_dropped``) when it cannot
    be signed (a MAVLink 1 frame)."""
    signed = signing.sign(frame, timestamp_of_unix_ns(time.time_ns()))
    if signed is None:
        counters.tx_unsigned_dropped += 1
    return signed


__all__ = ["admit", "sign_out"]
