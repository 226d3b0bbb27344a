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
    rx_foreign: int = 0


__all__ = ["LinkCounters"]
