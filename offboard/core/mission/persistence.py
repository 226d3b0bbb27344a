"""Where the accepted mission is kept across restarts: the seam :class:`MissionService` uses.

The core only names what it needs (:class:`MissionPersistence`); the shell that wires the
service injects an implementation: ``offboard.io.mission_store.MissionStore`` (an atomic
JSON file) in the daemon and ``offboard mission serve``, :class:`MemoryMissionStore` (this
process only) where nothing must outlive the process, such as tests.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from offboard.core.mission.items import RawItem
from offboard.core.mission.validate import EMPTY_MISSION, Mission
from offboard.errors import MissionError

MissionBuilder = Callable[[Sequence[RawItem]], Mission]
"""Validates raw items into a :class:`Mission` (raises :class:`MissionError`)."""


@dataclass(frozen=True)
class Restored:
    """What :meth:`MissionPersistence.load` found.

    Attributes:
        mission: the restored mission (empty if there was none or it was unusable).
        problem: why the stored mission could not be used, or None.
    """

    mission: Mission
    problem: str | None = None


class MissionPersistence(Protocol):
    """Keeps the accepted mission."""

    def save(self, mission: Mission) -> None:
        """Keep ``mission`` (an empty mission clears what is kept).

        Raises:
            MissionError: it could not be kept (``result`` MAV_MISSION_ERROR); what was
                kept before is untouched.
        """
        ...

    def load(self, build: MissionBuilder) -> Restored:
        """The kept mission, re-validated with ``build``; nothing kept is an empty mission.

        Never raises: an unusable or no longer valid mission is reported in
        :attr:`Restored.problem` and an empty mission used.
        """
        ...

    def save_progress(self, progress: Progress) -> None:
        """Keep where the mission is (best effort: a failure is not an error)."""
        ...

    def load_progress(self) -> Progress | None:
        """The progress kept, or None (never raises)."""
        ...


@dataclass(frozen=True)
class Progress:
    """Where the mission was: its ``opaque_id``, the current item and whether it flew.

    Attributes:
        opaque_id: the mission's id (progress of another mission is ignored).
        seq: the current item.
        active: the mission was being flown (not paused, complete or never started).
    """

    opaque_id: int
    seq: int
    active: bool


class MemoryMissionStore:
    """A :class:`MissionPersistence` that keeps the raw items in memory (this process only).

    Args:
        raw: items kept from the start (as if saved before), default none.
    """

    def __init__(self, raw: Sequence[RawItem] = ()) -> None:
        self.raw: tuple[RawItem, ...] = tuple(raw)
        """The items last saved, exactly as uploaded."""
        self.progress: Progress | None = None

    def save(self, mission: Mission) -> None:
        """Keep ``mission``'s raw items."""
        self.raw = tuple(mission.raw)

    def load(self, build: MissionBuilder) -> Restored:
        """The kept items re-validated with ``build`` (see :meth:`MissionPersistence.load`)."""
        if not self.raw:
            return Restored(EMPTY_MISSION)
        try:
            return Restored(build(self.raw))
        except MissionError as err:
            return Restored(EMPTY_MISSION, f"kept mission no longer valid: {err}")

    def save_progress(self, progress: Progress) -> None:
        """Keep ``progress``."""
        self.progress = progress

    def load_progress(self) -> Progress | None:
        """The progress kept."""
        return self.progress


__all__ = ["MemoryMissionStore", "MissionBuilder", "MissionPersistence", "Progress", "Restored"]
