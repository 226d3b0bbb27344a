"""A MAVLink component: the sender of a message (header ids) or its target (fields)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Peer:
    """A MAVLink component.

    Attributes:
        system_id: MAVLink system id (0: broadcast when used as a target).
        component_id: MAVLink component id (0: every component when used as a target).
    """

    system_id: int
    component_id: int


BROADCAST = Peer(0, 0)
"""The target of a message addressed to everybody (and the default target of requests)."""

__all__ = ["BROADCAST", "Peer"]
