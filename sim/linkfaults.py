"""Link faults of the emulator's UDP shell: datagram loss and delay jitter, seeded.

A :class:`FaultyQueue` stands between the emulator and its socket, one per direction. Every
datagram offered to it is dropped with probability ``loss`` and otherwise becomes due a
uniform random 0..``jitter_max_s`` later. Order is kept: a datagram never becomes due before
the one offered ahead of it (its due time is at least that one's), so jitter delays and
bunches datagrams but never reorders them (real links reorder rarely; the daemon drops a
state older than the last anyway).

Nothing sleeps here: the shell asks :meth:`FaultyQueue.next_due_s` for its ``select``
timeout and takes :meth:`FaultyQueue.due` datagrams when it wakes. Time is an argument (the
shell's monotonic clock, s). The draws come from one ``random.Random(seed)`` per queue, two per
datagram (loss, then delay, both always drawn), so the same sequence of datagrams meets the
same faults.
"""

from __future__ import annotations

import random
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class LinkFaults:
    """The faults of one direction of a link.

    Ranges are the emulator config's (:class:`sim.config.EmulatorConfig`).

    Attributes:
        loss: probability that a datagram is dropped (0..1).
        jitter_max_s: a datagram not dropped is delayed by a uniform 0..this, s (>= 0).
        seed: seed of the draws.
    """

    loss: float = 0.0
    jitter_max_s: float = 0.0
    seed: int = 0

    @property
    def active(self) -> bool:
        """Whether any datagram is dropped or delayed."""
        return self.loss > 0.0 or self.jitter_max_s > 0.0


class FaultyQueue:
    """Datagrams on their way through a faulty link, in order, each with its due time.

    Args:
        faults: what the link does to each datagram.
    """

    def __init__(self, faults: LinkFaults):
        self.faults = faults
        self._rng = random.Random(faults.seed)
        self._queue: deque[tuple[float, bytes]] = deque()
        self.offered = 0
        """Datagrams offered."""
        self.dropped = 0
        """Datagrams dropped."""

    def offer(self, data: bytes, now_s: float) -> None:
        """A datagram sent (or received) at ``now_s``, s: drop it or queue it."""
        self.offered += 1
        lost = self._rng.random() < self.faults.loss
        delay_s = self._rng.uniform(0.0, self.faults.jitter_max_s)
        if lost:
            self.dropped += 1
            return
        due_s = now_s + delay_s
        if self._queue:
            due_s = max(due_s, self._queue[-1][0])  # keep the order
        self._queue.append((due_s, data))

    def due(self, now_s: float) -> list[bytes]:
        """The datagrams due by ``now_s``, s, in order (taken off the queue)."""
        out: list[bytes] = []
        queue = self._queue
        while queue and queue[0][0] <= now_s:
            out.append(queue.popleft()[1])
        return out

    def next_due_s(self) -> float | None:
        """When the next datagram is due, s (None: the queue is empty)."""
        return self._queue[0][0] if self._queue else None

    def __len__(self) -> int:
        return len(self._queue)


__all__ = ["FaultyQueue", "LinkFaults"]
