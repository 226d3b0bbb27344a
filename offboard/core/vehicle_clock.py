"""The vehicle's time base: which state stamps to believe, and when it restarted. Pure.

The vehicle stamps its ATTITUDE and LOCAL_POSITION_NED with ``time_boot_ms``, its time since
boot. A stamp is judged against the last one believed:

* at or after it, by at most :data:`JUMP_MS`: in order, believed;
* behind it by at most :data:`JUMP_MS`: reordered on the link, dropped;
* further away either way (backwards: the vehicle may have restarted; forwards: the stream
  may have paused, or the stamp is corrupt): a *candidate* new time base, dropped and
  counted unless the vehicle corroborates it. It does when :data:`CONFIRM_STAMPS`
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

    def reset(self) -> None:
        """Forget the time base (the next stamp is believed as it comes)."""
        self.last_ms = None
        self._candidate = None

    def judge(self, stamp_ms: int) -> Judgement:
        """Judge one ``time_boot_ms`` (ms) of ATTITUDE or LOCAL_POSITION_NED."""
        last = self.last_ms
        if last is None:
            self.last_ms = stamp_ms
            return Judgement.IN_ORDER
        if last <= stamp_ms <= last + self.jump_ms:
            self._candidate = None
            self.last_ms = stamp_ms
            return Judgement.IN_ORDER
        if last - self.jump_ms <= stamp_ms < last:
            self._candidate = None
            return Judgement.REORDERED
        return self._on_candidate(stamp_ms)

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
        self.previous_ms = last
        self.last_ms = stamp_ms
        if last is not None and first_ms > last:
            return Judgement.JUMP
        return Judgement.RESTART


__all__ = ["CONFIRM_STAMPS", "HEARTBEAT_CONFIRMS_AFTER", "JUMP_MS", "Judgement", "VehicleClock"]
