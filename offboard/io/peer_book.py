"""Who is where on a datagram link: the address each MAVLink component spoke from, and in
which MAVLink version, so that a reply goes only to the peer that asked, in its own version.

MAVLink's routing rule, on one socket: a message with a target (``target_system`` /
``target_component``) goes only to the address its target was last heard from; a message
without one (HEARTBEAT, telemetry, STATUSTEXT), or for a target never heard, goes to every
peer. Two ground stations with the same ids (QGC and MAVProxy both default to 255/190) are
one component to MAVLink: the reply goes to whichever of them spoke last.
"""

from __future__ import annotations

from collections import OrderedDict

from offboard.mavlink.messages import Peer

Address = tuple[str, int]
"""An (IPv4 address, UDP port)."""
MAX_COMPONENTS = 64
"""Components remembered (the least recently heard is forgotten first)."""


class PeerBook:
    """The address and MAVLink version of each component heard on a link."""

    def __init__(self) -> None:
        self._where: OrderedDict[tuple[int, int], Address] = OrderedDict()
        self._v1: dict[Address, bool] = {}
        self._last: tuple[Address, int, int, bool] | None = None
        """The last :meth:`learn`'s arguments: learning them again changes nothing."""

    def learn(self, address: Address, system_id: int, component_id: int, v1: bool) -> None:
        """A frame from ``(system_id, component_id)`` arrived from ``address`` (``v1``: in a
        MAVLink 1 frame)."""
        learned = (address, system_id, component_id, v1)
        if learned == self._last:
            return  # (the same sender again, from the same address: already the latest)
        self._last = learned
        key = (system_id, component_id)
        self._where[key] = address
        self._where.move_to_end(key)
        while len(self._where) > MAX_COMPONENTS:
            self._where.popitem(last=False)
        self._v1[address] = v1
        if len(self._v1) > MAX_COMPONENTS:
            live = set(self._where.values())
            self._v1 = {a: v for a, v in self._v1.items() if a in live}

    def route(self, target: Peer | None) -> tuple[Address, ...] | None:
        """Where a message for ``target`` goes: the addresses its component (or, for
        component 0, any component of its system) was heard from; None: to every peer (no
        target, the broadcast target, or one never heard)."""
        if target is None or target.system_id == 0:
            return None
        if target.component_id != 0:
            found = self._where.get((target.system_id, target.component_id))
            return None if found is None else (found,)
        found_all = tuple(
            dict.fromkeys(a for (s, _), a in self._where.items() if s == target.system_id)
        )
        return found_all or None

    def speaks_v1(self, address: Address) -> bool:
        """Whether the last frame from ``address`` was MAVLink 1."""
        return self._v1.get(address, False)


__all__ = ["MAX_COMPONENTS", "Address", "PeerBook"]
