"""One complete model-frame state from the vehicle's ATTITUDE and LOCAL_POSITION_NED.

The two messages arrive separately; a state exists only once both of one stamp (lockstep)
or of close stamps (real time) are in. The conversion goes through :mod:`offboard.core.frames`.
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.core.frames import state_from_mavlink
from offboard.core.model import FloatArray
from offboard.mavlink.messages import StampedAttitude, StampedPosition


@dataclass(frozen=True)
class CompleteState:
    """A model-frame state built from ATTITUDE and LOCAL_POSITION_NED of one stamp.

    Attributes:
        time_boot_ms: the vehicle's stamp, ms.
        state: the 12-vector, model frame.
        arrival_ns: when the completing datagram arrived (``time.time_ns`` clock, the kernel's
            receive timestamp where available).
        read_ns: when the daemon read that datagram (same clock).
        received_s: monotonic time it was assembled, s.
    """

    time_boot_ms: int
    state: FloatArray
    arrival_ns: int
    read_ns: int
    received_s: float


class StateAssembler:
    """Pairs ATTITUDE and LOCAL_POSITION_NED into one state.

    Args:
        max_skew_ms: largest stamp difference between the two messages of a state. 0 (lockstep)
            pairs equal stamps only and consumes the pair; a positive value (real time, where
            an autopilot publishes the two messages on their own schedules) pairs the latest
            of each whenever they are that close, and a state is made on every new message.
    """

    def __init__(self, max_skew_ms: int = 0) -> None:
        self.max_skew_ms = max_skew_ms
        self._attitude: StampedAttitude | None = None
        self._position: StampedPosition | None = None
        self.last_stamp_ms: int | None = None

    @property
    def half(self) -> bool:
        """Whether one message of a state is in and its other half not yet (lockstep: the
        emulator sends the other at once)."""
        return (self._attitude is None) != (self._position is None)

    def reset(self) -> None:
        """Forget everything (the vehicle restarted)."""
        self._attitude = None
        self._position = None
        self.last_stamp_ms = None

    def add(
        self,
        value: StampedAttitude | StampedPosition,
        arrival_ns: int,
        now_s: float,
        read_ns: int | None = None,
    ) -> CompleteState | None:
        """Take one message; returns a state when it completes one (stamp: the newer one)."""
        if isinstance(value, StampedAttitude):
            self._attitude = value
        else:
            self._position = value
        att, pos = self._attitude, self._position
        if att is None or pos is None:
            return None
        if abs(att.time_boot_ms - pos.time_boot_ms) > self.max_skew_ms:
            return None
        stamp_ms = max(att.time_boot_ms, pos.time_boot_ms)
        self.last_stamp_ms = stamp_ms
        if self.max_skew_ms == 0:
            self._attitude = None
            self._position = None
        xi = state_from_mavlink(att.attitude, pos.position)
        read = arrival_ns if read_ns is None else read_ns
        return CompleteState(stamp_ms, xi, arrival_ns, read, now_s)


__all__ = ["CompleteState", "StateAssembler"]
