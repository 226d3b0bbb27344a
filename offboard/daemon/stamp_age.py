"""How old a vehicle message is, from its stamp: the link's delay included, not only the wait.

The age from arrival (``now - received``) misses the time a message spent on the link. On a
link with jitter that time varies from datagram to datagram (0..30 ms on the emulator's
``--link-jitter-ms 30``), and a delay compensator that carries the state over its age then
carries it too little. The vehicle stamps its messages on its own clock; the smallest
``received - stamp`` seen lately is that clock's offset plus the link's quickest passage, so

    age = now - (stamp + min offset) = (now - received) + (offset - min offset)

is the age from arrival plus how much slower than the quickest datagram this one came. The
minimum is taken over the last :data:`WINDOW_S` of arrivals (a monotonic deque), so a slow
drift of the two clocks is followed. A message whose offset exceeds the minimum by more than
``resync_s`` is taken as a step of the vehicle's clock (a restart, a stall the vehicle
skipped), not as link delay: the window restarts from it.

Time is an argument (the daemon's monotonic seconds); nothing here reads a clock.
"""

from __future__ import annotations

from collections import deque

WINDOW_S = 10.0
"""Arrivals the minimum offset is taken over, s."""
RESYNC_S = 0.1
"""Default: an offset this far above the minimum is a clock step, s (two control periods)."""


class StampAge:
    """Ages of stamped messages from one vehicle clock.

    Args:
        window_s: how far back the minimum offset reaches, s.
        resync_s: an offset this far above the minimum restarts the window, s.
    """

    def __init__(self, window_s: float = WINDOW_S, resync_s: float = RESYNC_S):
        self.window_s = window_s
        self.resync_s = resync_s
        self._offsets: deque[tuple[float, float]] = deque()
        """(received_s, offset_s), offsets increasing from the front: the front is the min."""
        self.resyncs = 0
        """Clock steps seen."""

    def reset(self) -> None:
        """Forget the offsets (the vehicle restarted)."""
        self._offsets.clear()

    def observe(self, stamp_s: float, received_s: float) -> None:
        """A message stamped ``stamp_s`` (vehicle clock, s) read at ``received_s`` (ours, s)."""
        offset = received_s - stamp_s
        offsets = self._offsets
        if offsets and offset - offsets[0][1] > self.resync_s:
            self.resyncs += 1
            offsets.clear()
        while offsets and offsets[-1][1] >= offset:
            offsets.pop()
        offsets.append((received_s, offset))
        while offsets[0][0] < received_s - self.window_s:
            offsets.popleft()

    def age_s(self, stamp_s: float, now_s: float, received_s: float) -> float:
        """Age at ``now_s`` of the message stamped ``stamp_s`` and read at ``received_s``, s.

        Never less than the age from arrival (``now_s - received_s``); that age alone before
        any message was observed.
        """
        since_arrival = max(now_s - received_s, 0.0)
        if not self._offsets:
            return since_arrival
        on_link = (received_s - stamp_s) - self._offsets[0][1]
        return since_arrival + min(max(on_link, 0.0), self.resync_s)


__all__ = ["RESYNC_S", "WINDOW_S", "StampAge"]
