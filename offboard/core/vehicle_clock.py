"""The vehicle's time base: which state stamps to believe, and when it restarted. Pure.

The vehicle stamps its ATTITUDE and LOCAL_POSITION_NED with ``time_boot_ms``, its time since
boot. A stamp is judged against the last one believed:

* at or after it, by at most :data:`JUMP_MS`: in order, believed;
* behind it by at most :data:`JUMP_MS`: reordered on the link, dropped;
* ahead of it by at most :data:`FORWARD_JUMP_MS` (the stream paused): believed, but
  provisionally: if the next stamps continue the time base from before the jump, the jump
  was an outlier and they are believed as in order (no restart);
* further away either way (backwards: the vehicle may have restarted; forwards beyond a
  minute: a corrupt stamp, or a pause long enough to be one): a *candidate* new time base,
  dropped and counted unless the vehicle corroborates it. It does when :data:`CONFIRM_STAMPS`
  consecutive stamps (nothing on the old time base in between) lie on the new base, each at
  or after the one before by at most :data:`JUMP_MS`, or when its HEARTBEAT arrives after
  :data:`HEARTBEAT_CONFIRMS_AFTER` of them (a HEARTBEAT carries no time: alone it says
  nothing of a stamp). Then a backward jump is a restart
  (:attr:`Judgement.RESTART`), a forward one a pause in the stream (:attr:`Judgement.JUMP`),
  and the stamp that confirmed it is believed. A lone outlier (one packet stamped 2^31 ms,
  between stamps of the old base) is dropped: a stamp on the old base ends the candidate.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

JUMP_MS = 1000
"""A stamp this far from the last believed one is on another time base, ms."""
CONFIRM_STAMPS = 3
"""Consecutive stamps on a new time base that make it believed (the first one included)."""
FORWARD_JUMP_MS = 60_000
"""A stamp up to this far ahead of the last believed one is believed at once (provisionally:
a pause in the stream), ms."""
HEARTBEAT_CONFIRMS_AFTER = 2
"""Consecutive stamps on a new time base after which the vehicle's HEARTBEAT confirms it."""


class Judgement(enum.Enum):
    """What to do with a stamp."""

    IN_ORDER = "in_order"
    """Believe it (on the time base believed)."""
    REORDERED = "reordered"
    """Drop it: older than the last believed, a reordered datagram."""
    OUTLIER = "outlier"
    """Drop it: on another time base not corroborated (yet)."""
    RESTART = "restart"
    """Believe it: the vehicle restarted (its time went back), corroborated."""
    JUMP = "jump"
    """Believe it: the vehicle's time went forward (a pause in the stream), corroborated."""


@dataclass
class _Candidate:
    first_ms: int
    last_ms: int
    count: int


class VehicleClock:
    """Judges each state stamp of one vehicle (see the module docstring).

    Args:
        jump_ms: the distance that makes a stamp a candidate new time base, ms.
        confirm_stamps: consecutive stamps on the new base that confirm it (>= 1).
    """

    def __init__(self, jump_ms: int = JUMP_MS, confirm_stamps: int = CONFIRM_STAMPS) -> None:
        self.jump_ms = jump_ms
        self.confirm_stamps = max(1, confirm_stamps)
        self.last_ms: int | None = None
        """The last stamp believed, ms (None: none yet)."""
        self.previous_ms: int | None = None
        """After a RESTART or JUMP: the last stamp of the old time base, ms."""
        self.outliers = 0
        """Stamps dropped as uncorroborated (lone outliers, and the first stamps of a new
        time base before it was confirmed)."""
        self._candidate: _Candidate | None = None
        self._before_jump_ms: int | None = None
        """The last stamp before a provisional forward jump (None: none pending)."""
        self._since_jump = 0

    def reset(self) -> None:
        """Forget the time base (the next stamp is believed as it comes)."""
        self.last_ms = None
        self._candidate = None
        self._before_jump_ms = None

    def judge(self, stamp_ms: int) -> Judgement:
        """Judge one ``time_boot_ms`` (ms) of ATTITUDE or LOCAL_POSITION_NED."""
        last = self.last_ms
        if last is None:
            self.last_ms = stamp_ms
            return Judgement.IN_ORDER
        if last <= stamp_ms <= last + self.jump_ms:
            self._in_order(stamp_ms)
            return Judgement.IN_ORDER
        if last - self.jump_ms <= stamp_ms < last:
            self._candidate = None
            return Judgement.REORDERED
        before = self._before_jump_ms
        if before is not None and before <= stamp_ms <= before + self.jump_ms:
            self.outliers += 1  # the jump was an outlier: back on the old time base
            self._before_jump_ms = None
            self._in_order(stamp_ms)
            return Judgement.IN_ORDER
        if last < stamp_ms <= last + FORWARD_JUMP_MS:
            self._in_order(stamp_ms)
            self._before_jump_ms, self._since_jump = last, 0
            return Judgement.IN_ORDER
        return self._on_candidate(stamp_ms)

    def _in_order(self, stamp_ms: int) -> None:
        self._candidate = None
        self.last_ms = stamp_ms
        if self._before_jump_ms is not None:
            self._since_jump += 1
            if self._since_jump > self.confirm_stamps:  # the jump was the vehicle's own
                self._before_jump_ms = None

    def heartbeat(self) -> Judgement | None:
        """The vehicle's HEARTBEAT arrived: it corroborates a candidate with at least
        :data:`HEARTBEAT_CONFIRMS_AFTER` stamps (RESTART or JUMP: its latest stamp is the
        last believed); None: nothing confirmed."""
        candidate = self._candidate
        if candidate is None or candidate.count < HEARTBEAT_CONFIRMS_AFTER:
            return None
        return self._believe(candidate.first_ms, candidate.last_ms)

    def _on_candidate(self, stamp_ms: int) -> Judgement:
        candidate = self._candidate
        if candidate is not None and 0 <= stamp_ms - candidate.last_ms <= self.jump_ms:
            candidate.last_ms = stamp_ms
            candidate.count += 1
        else:
            candidate = self._candidate = _Candidate(stamp_ms, stamp_ms, 1)
        if candidate.count >= self.confirm_stamps:
            return self._believe(candidate.first_ms, stamp_ms)
        self.outliers += 1
        return Judgement.OUTLIER

    def _believe(self, first_ms: int, stamp_ms: int) -> Judgement:
        last = self.last_ms
        self._candidate = None
        self._before_jump_ms = None
        self.previous_ms = last
        self.last_ms = stamp_ms
        if last is not None and first_ms > last:
            return Judgement.JUMP
        return Judgement.RESTART


__all__ = [
    "CONFIRM_STAMPS",
    "FORWARD_JUMP_MS",
    "HEARTBEAT_CONFIRMS_AFTER",
    "JUMP_MS",
    "Judgement",
    "VehicleClock",
]
