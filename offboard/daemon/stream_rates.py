"""MAV_CMD_SET_MESSAGE_INTERVAL on the GCS link: how often each stream goes to ground stations.

The streams a ground station may set are the vehicle telemetry the daemon relays (ATTITUDE,
LOCAL_POSITION_NED, SYS_STATUS, ESC_STATUS) and the telemetry it generates (DEBUG_VECT
``mpc``, NAMED_VALUE_FLOAT ``wp_dist`` / ``wp_eta``); other modules may add theirs
(:meth:`StreamRates.add_stream`).

Relayed streams are rate-limited here, at the relay; the request is **not** forwarded to the
vehicle: the controller needs the vehicle's state at ``daemon.stream_rate_hz`` whatever a
ground station would like to see, so a GCS asking for 1 Hz ATTITUDE must not slow the
control loop's input. Consequently a stream cannot go faster than the vehicle (or the daemon)
produces it: a shorter interval is accepted and means "every one". One setting holds for
every ground station on the link.

Interval (param2, us): ``-1`` stops the stream, ``0`` restores its default (every message),
a positive value up to :data:`MAX_INTERVAL_US` sets it; anything else (NaN, other negative
values, longer) is refused with MAV_RESULT_DENIED and the setting in force is kept; an id
that is not one of the streams is MAV_RESULT_UNSUPPORTED.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from offboard.mavlink.messages.enums import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MSG_ID_ATTITUDE,
    MSG_ID_ESC_STATUS,
    MSG_ID_LOCAL_POSITION_NED,
    MSG_ID_SYS_STATUS,
)

MSG_ID_DEBUG_VECT = 250
MSG_ID_NAMED_VALUE_FLOAT = 251
RELAYED_STREAMS = frozenset(
    {MSG_ID_ATTITUDE, MSG_ID_LOCAL_POSITION_NED, MSG_ID_SYS_STATUS, MSG_ID_ESC_STATUS}
)
"""Vehicle streams relayed to ground stations whose rate a GCS may set."""
GENERATED_STREAMS = frozenset({MSG_ID_DEBUG_VECT, MSG_ID_NAMED_VALUE_FLOAT})
"""The daemon's own streams whose rate a GCS may set."""
MAX_INTERVAL_US = 60_000_000.0
"""Longest interval accepted, us (one a minute)."""
STOP_US = -1.0
DEFAULT_US = 0.0


class StreamRates:
    """Per-stream intervals set by ground stations, and the rate limiter that applies them.

    Args:
        clock: monotonic clock, s.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self._clock = clock
        self._streams: set[int] = set(RELAYED_STREAMS | GENERATED_STREAMS)
        self._interval_s: dict[int, float] = {}
        """Streams with a setting: interval, s (inf: stopped)."""
        self._next_s: dict[int, float] = {}

    def add_stream(self, message_id: int) -> None:
        """Let ground stations set the rate of ``message_id`` too (a stream another module
        sends through :meth:`allow`)."""
        self._streams.add(message_id)

    def streams(self) -> frozenset[int]:
        """The message ids whose rate may be set."""
        return frozenset(self._streams)

    def set_interval(self, message_id: float, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL's params 1 and 2; the MAV_RESULT to answer."""
        if not math.isfinite(message_id) or int(message_id) != message_id:
            return MAV_RESULT_DENIED
        stream = int(message_id)
        if stream not in self._streams:
            return MAV_RESULT_UNSUPPORTED
        if not math.isfinite(interval_us):
            return MAV_RESULT_DENIED
        if interval_us == STOP_US:
            self._interval_s[stream] = math.inf
        elif interval_us == DEFAULT_US:
            self._interval_s.pop(stream, None)
        elif 0.0 < interval_us <= MAX_INTERVAL_US:
            self._interval_s[stream] = interval_us * 1e-6
        else:
            return MAV_RESULT_DENIED
        self._next_s.pop(stream, None)
        return MAV_RESULT_ACCEPTED

    def interval_us(self, message_id: int) -> float | None:
        """The interval set for a stream, us (-1: stopped), or None: its default."""
        interval = self._interval_s.get(message_id)
        if interval is None:
            return None
        return STOP_US if math.isinf(interval) else interval * 1e6

    def allow(self, message_id: int) -> bool:
        """Whether a message of ``message_id`` may go to ground stations now (if it does,
        the next one of that stream is due one interval later)."""
        interval = self._interval_s.get(message_id)
        if interval is None:
            return True
        if math.isinf(interval):
            return False
        now = self._clock()
        due = self._next_s.get(message_id, -math.inf)
        if now < due:
            return False
        # keep the cadence (a 50 Hz source thinned to 10 Hz passes every 5th), unless late
        self._next_s[message_id] = due + interval if now - due < interval else now + interval
        return True


__all__ = [
    "GENERATED_STREAMS",
    "MAX_INTERVAL_US",
    "MSG_ID_DEBUG_VECT",
    "MSG_ID_NAMED_VALUE_FLOAT",
    "RELAYED_STREAMS",
    "StreamRates",
]
