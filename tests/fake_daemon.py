"""A scripted stand-in for the daemon's GCS link, for the operator-command tests.

Not a test module. :class:`FakeDaemon` binds ``udpin:127.0.0.1:0`` with an
:class:`offboard.io.udp.UdpEndpoint` as sysid 1 / compid 191 and speaks the wire contract the
ground side expects (README, 'Operator commands'): it answers COMMAND_LONG through a scripted
``on_command`` (replies sent after a delay each, or nothing: the command is "dropped"), sends
the values of :meth:`FakeDaemon.stream` to its peers every ``period_s`` (as the daemon, or as
the vehicle, compid 1, as the daemon relays them), and re-sends its latest STATUSTEXT to a
peer it hears for the first time. It runs in a thread on ``select``; every wait is bounded.
"""

from __future__ import annotations

import heapq
import itertools
import math
import select
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from offboard.core.frames import AttitudeFRD, LocalPositionNED
from offboard.io.udp import UdpEndpoint
from offboard.mavlink.codec import Encodable, decode_message
from offboard.mavlink.messages import (
    CommandAck,
    CommandLong,
    Heartbeat,
    Peer,
    StampedAttitude,
    StampedPosition,
    StatusText,
)
from offboard.mavlink.messages.enums import (
    MAV_AUTOPILOT_GENERIC,
    MAV_AUTOPILOT_INVALID,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_STATE_ACTIVE,
    MAV_STATE_STANDBY,
    MAV_TYPE_ONBOARD_CONTROLLER,
    MAV_TYPE_QUADROTOR,
)

DAEMON = Peer(1, 191)
VEHICLE = Peer(1, 1)

Reply = tuple[float, Encodable]
"""(delay after the command arrived, s; value the daemon sends)."""
OnCommand = Callable[[CommandLong, int], Sequence[Reply]]
"""Called with each COMMAND_LONG and how many came before it; returns the replies."""


def ack(cmd: CommandLong, result: int, delay_s: float = 0.0) -> Reply:
    """A COMMAND_ACK from the daemon to the command's sender."""
    return (delay_s, CommandAck(DAEMON, cmd.source, cmd.command, result))


def text(message: str, severity: int = 4, delay_s: float = 0.0) -> Reply:
    """A STATUSTEXT from the daemon (severity 4: WARNING)."""
    return (delay_s, StatusText(severity, message))


def daemon_heartbeat(session_number: int, armed: bool) -> Heartbeat:
    """The daemon's HEARTBEAT in session state ``session_number``."""
    flags = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    status = MAV_STATE_ACTIVE if armed else MAV_STATE_STANDBY
    return Heartbeat(
        DAEMON, MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, flags, session_number, status
    )


def vehicle_heartbeat(mode: int, armed: bool) -> Heartbeat:
    """The vehicle's HEARTBEAT in GenericMode ``mode``."""
    flags = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    status = MAV_STATE_ACTIVE if armed else MAV_STATE_STANDBY
    return Heartbeat(VEHICLE, MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_GENERIC, flags, mode, status)


def position(
    north_m: float, east_m: float, down_m: float, velocity: Sequence[float] = (0.0, 0.0, 0.0)
) -> StampedPosition:
    """LOCAL_POSITION_NED (m, m/s)."""
    vn, ve, vd = velocity
    return StampedPosition(0, LocalPositionNED(north_m, east_m, down_m, vn, ve, vd))


def attitude(roll_rad: float, pitch_rad: float, yaw_rad: float) -> StampedAttitude:
    """ATTITUDE with zero rates."""
    return StampedAttitude(0, AttitudeFRD(roll_rad, pitch_rad, yaw_rad, 0.0, 0.0, 0.0))


@dataclass(frozen=True)
class Received:
    """A COMMAND_LONG as the fake received it, and when (monotonic s)."""

    command: CommandLong
    at_s: float


class FakeDaemon:
    """The daemon's GCS link, scripted.

    Args:
        on_command: the replies to each COMMAND_LONG (default: none, as a daemon that never
            answers).
        period_s: how often the stream goes out, s.
        replay: the STATUSTEXT it re-sends to each new peer (None: none).
    """

    def __init__(
        self,
        on_command: OnCommand | None = None,
        period_s: float = 0.05,
        replay: StatusText | None = None,
    ) -> None:
        self.endpoint = UdpEndpoint("udpin:127.0.0.1:0", DAEMON.system_id, DAEMON.component_id)
        self.on_command = on_command
        self.period_s = period_s
        self.replay = replay
        self.received: list[Received] = []
        self.gcs_heartbeats = 0
        self._streams: dict[str, tuple[Encodable, Peer]] = {}
        self._due: list[tuple[float, int, Encodable]] = []
        self._order = itertools.count()
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-daemon", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """Where a ground station connects: ``udpout:127.0.0.1:PORT``."""
        return f"udpout:127.0.0.1:{self.endpoint.local_port}"

    def stream(self, key: str, value: Encodable | None, sender: Peer = DAEMON) -> None:
        """Send ``value`` as ``sender`` every period from now on (None: stop stream ``key``)."""
        with self._lock:
            if value is None:
                self._streams.pop(key, None)
            else:
                self._streams[key] = (value, sender)

    def send_later(self, delay_s: float, value: Encodable) -> None:
        """Send ``value`` (as the daemon) ``delay_s`` from now."""
        with self._lock:
            heapq.heappush(self._due, (time.monotonic() + delay_s, next(self._order), value))

    def wait_commands(self, count: int, timeout_s: float) -> list[Received]:
        """The COMMAND_LONGs received, once there are ``count`` (or after ``timeout_s``)."""
        with self._changed:
            self._changed.wait_for(lambda: len(self.received) >= count, timeout_s)
            return list(self.received)

    def close(self) -> None:
        """Stop the thread and close the socket."""
        self._stop.set()
        self._thread.join(2.0)
        self.endpoint.close()

    def __enter__(self) -> FakeDaemon:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        next_stream_s = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                first_due = self._due[0][0] if self._due else math.inf
            wake = min(next_stream_s, first_due, now + 0.1)
            readable, _, _ = select.select([self.endpoint], [], [], max(0.0, wake - now))
            if readable:
                self._handle_incoming()
            now = time.monotonic()
            self._send_due(now)
            if now >= next_stream_s:
                next_stream_s = now + self.period_s
                with self._lock:
                    streams = list(self._streams.values())
                for value, sender in streams:
                    self.endpoint.send(value, sender)

    def _handle_incoming(self) -> None:
        peers_before = set(self.endpoint.peers)
        for msg, _ in self.endpoint.receive():
            value = decode_message(msg, {"COMMAND_LONG", "HEARTBEAT"})
            if isinstance(value, Heartbeat):
                self.gcs_heartbeats += 1
            elif isinstance(value, CommandLong):
                self._command(value)
        if set(self.endpoint.peers) - peers_before and self.replay is not None:
            self.endpoint.send(self.replay)

    def _command(self, cmd: CommandLong) -> None:
        with self._changed:
            index = len(self.received)
            self.received.append(Received(cmd, time.monotonic()))
            self._changed.notify_all()
        replies = self.on_command(cmd, index) if self.on_command is not None else ()
        for delay_s, value in replies:
            self.send_later(delay_s, value)

    def _send_due(self, now: float) -> None:
        while True:
            with self._lock:
                if not self._due or self._due[0][0] > now:
                    return
                _, _, value = heapq.heappop(self._due)
            self.endpoint.send(value)


__all__ = [
    "DAEMON",
    "VEHICLE",
    "FakeDaemon",
    "Received",
    "ack",
    "attitude",
    "daemon_heartbeat",
    "position",
    "text",
    "vehicle_heartbeat",
]
