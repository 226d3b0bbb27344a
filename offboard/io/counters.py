"""Traffic counters of one MAVLink endpoint (UDP or a stream)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class LinkCounters:
    """Traffic counters of one endpoint.

    Attributes:
        rx_datagrams: datagrams read (UDP) or reads that returned bytes (TCP, serial).
        rx_messages: frames parsed.
        rx_bad: bad stretches dropped (garbage, bad CRC, truncated frames).
        tx_messages: frames sent.
        tx_errors: frames not sent (a send error, a full buffer, or the link down).
        link_drops: times a stream link went away (a TCP peer closed or reset, a serial
            device vanished); always 0 on UDP.
        link_reconnects: times a stream link came back after a drop.
        rx_unsigned: frames refused because they were not signed (signing on, message not
            on the link's allow-list); always 0 with signing off.
        rx_allowed_unsigned: unsigned frames let through by the allow-list (signing on).
        rx_bad_signature: signed frames refused: the signature does not match our key.
        rx_replayed: signed frames refused: timestamp not newer than the last of their
            stream, or a new stream's more than a minute behind ours (a replay).
        tx_unsigned_dropped: frames not sent because they could not be signed (a MAVLink 1
            frame relayed onto a signing link).
        rx_foreign: datagrams dropped unread because they came from another address than
            the link's one peer (a pinned UDP link: the ``udpout`` target, or the
            configured peer of a ``udpin`` one); always 0 on a stream.
    """

    rx_datagrams: int = 0
    rx_messages: int = 0
    rx_bad: int = 0
    tx_messages: int = 0
    tx_errors: int = 0
    link_drops: int = 0
    link_reconnects: int = 0
    rx_unsigned: int = 0
    rx_allowed_unsigned: int = 0
    rx_bad_signature: int = 0
    rx_replayed: int = 0
    tx_unsigned_dropped: int = 0
    rx_foreign: int = 0

    @property
    def rx_refused(self) -> int:
        """Frames refused by signing (unsigned, bad signature, replayed)."""
        return self.rx_unsigned + self.rx_bad_signature + self.rx_replayed


__all__ = ["LinkCounters"]
