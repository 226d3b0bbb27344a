"""A setpoint stream: when its current run began and its latest setpoint (sim time)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class CommandStream:
    """The offboard command stream: when its current run began and its latest command.

    A valid command addressed to the vehicle is :meth:`seen`; a gap longer than
    ``timeout_us`` ends a run and the next command starts a new one.

    Attributes:
        timeout_us: the longest gap within a run, us.
        start_us: sim time of the first command of the current run, us (``None``: none yet).
        last_us: sim time of the latest command, us (``None``: none yet).
    """

    timeout_us: int
    start_us: int | None = None
    last_us: int | None = None

    def seen(self, now_us: int) -> None:
        """A valid command at sim time ``now_us``, us."""
        if self.start_us is None or self.last_us is None or now_us - self.last_us > self.timeout_us:
            self.start_us = now_us
        self.last_us = now_us

    def age_us(self, now_us: int) -> int | None:
        """How long ago the latest command came, us (``None``: never)."""
        return None if self.last_us is None else now_us - self.last_us

    def live(self, now_us: int, min_duration_us: int) -> bool:
        """Whether the stream is live at ``now_us``: the latest command at most
        ``timeout_us`` old and the run at least ``min_duration_us`` long, us."""
        if self.start_us is None or self.last_us is None:
            return False
        return (
            now_us - self.last_us <= self.timeout_us and now_us - self.start_us >= min_duration_us
        )


__all__ = ["CommandStream"]
