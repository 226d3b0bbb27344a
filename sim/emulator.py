"""The MAVLink vehicle emulator: a thin link shell around :class:`sim.vehicle.Vehicle`.

Connection (parsed by :func:`offboard.io.link_url.parse_link_url` with its server forms,
which also takes ``udp:`` for ``udpin:``):

* ``udpin:HOST:PORT`` listens (port 0 picks a free port, see :attr:`Emulator.port`) and
  sends to every peer heard from in the last :data:`PEER_TIMEOUT_S` seconds (a daemon
  connects with ``udpout:HOST:PORT``);
* ``udpout:HOST:PORT`` sends to that address from an ephemeral port (the peer listens with
  ``udpin:``) and accepts replies from anyone;
* ``tcpin:HOST:PORT`` (a TCP server, one client at a time), ``pty:[BAUD]`` (a pty pair, the
  slave for the client) and ``serial:DEVICE:BAUD`` (a real device): byte streams, see
  :mod:`sim.stream_links` (parsed with a stream parser; on pty and serial what the emulator
  sends is paced at the baud rate, and what does not fit the line is dropped and counted).

Clocks:

* **Real time**: sim time follows ``time.monotonic``; the plant advances in
  ``emulator.physics_step_s`` steps. Datagrams are read at step boundaries, after the step
  that ends there has been integrated, as an autopilot's control loop reads its link: a motor
  command acts from the first boundary after its arrival (0..one physics step late, never
  early), which is what ``mpc.actuator_delay_s`` of about half a physics step models.
  ATTITUDE and LOCAL_POSITION_NED stream at ``telemetry_rate_hz``
  (MAV_CMD_SET_MESSAGE_INTERVAL changes it), ESC_STATUS at ``esc_rate_hz``, HEARTBEAT and
  SYS_STATUS at 1 Hz, all stamped with sim time. Messages go out after physics steps, so
  rates above ``1 / physics_step_s`` (100 Hz) are capped.
* **Lockstep**: at sim time t_k the emulator sends ATTITUDE then LOCAL_POSITION_NED, both
  with ``time_boot_ms = round(t_k * 1000)``, then ESC_STATUS (``time_usec`` = t_k in us);
  it then waits for a SET_ACTUATOR_CONTROL_TARGET addressed to it whose ``time_usec`` equals
  ``time_boot_ms * 1000`` (other stamps are stale and ignored). When it arrives, the
  command (if armed and valid) is applied over [t_k, t_k + Ts], Ts = ``mpc.period_s``; the
  plant advances and the state at t_k+1 is published. While waiting it re-sends the current
  state every ``lockstep_resend_s`` of wall time and sends HEARTBEAT / SYS_STATUS at 1 Hz
  wall. If no matching command comes within ``lockstep_timeout_s`` of wall time it advances
  one step as if none came (so command loss shows in sim time and the failsafe engages).

Link faults (``link_loss``, ``link_jitter_max_s``, ``uplink_*``, :mod:`sim.linkfaults`): every
datagram the emulator sends passes a downlink :class:`~sim.linkfaults.FaultyQueue` (dropped, or
due a random 0..jitter later, order kept) and every datagram it receives an uplink one, before
the vehicle sees it. The queues are flushed when the loop wakes; their next due time bounds the
``select`` timeout, so a delayed datagram leaves on time without any sleep in the loop. In
lockstep only loss applies (the config refuses jitter there): a dropped state or command costs
the re-send after ``lockstep_resend_s`` of wall time, or past ``lockstep_timeout_s`` a step
without a command (the failsafe counts it), so a lockstep run with loss is still deterministic
in sim time only as long as no timeout fires.

Events: every STATUSTEXT the vehicle sends is also handed to ``on_text`` (with the sim time),
which ``offboard-sim serve`` writes to stderr, so a log or a test sees "armed", "FAILSAFE ..."
and "CRASH ..." without listening on the link.

No busy waiting: the loop sleeps in ``select`` on the socket and a wake-up socket that
:meth:`Emulator.stop` writes to (safe from a signal handler or another thread).
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

from offboard.config import Config
from offboard.errors import ConfigError, LinkError
from offboard.io.counters import LinkCounters
from offboard.io.link_signing import admit, sign_out
from offboard.io.link_url import (
    SERVER_FORMS,
    LinkUrl,
    PtyUrl,
    SerialUrl,
    TcpUrl,
    parse_link_url,
)
from offboard.io.udp import MAX_DATAGRAM_BYTES, UdpUrl
from offboard.mavlink.codec import (
    VEHICLE_INPUTS,
    Encoder,
    ParsedDatagram,
    decode_parsed,
    parse_datagram,
)
from offboard.mavlink.messages import StatusText
from offboard.mavlink.signing import LinkSigning
from sim.config import EmulatorConfig
from sim.linkfaults import FaultyQueue, LinkFaults
from sim.stream_links import (
    EmulatorLink,
    PtyLink,
    SerialDeviceLink,
    TcpServerLink,
    telemetry_budget,
)
from sim.vehicle import Outbound, StepRecord, VehicleSettings, build_vehicle

PEER_TIMEOUT_S = 10.0
"""udpin: a peer not heard from for this long no longer receives telemetry, s."""
MAX_CATCH_UP_S = 0.5
"""Real time: a stall longer than this is skipped rather than integrated in a burst, s."""


def url_text(endpoint: UdpUrl, port: int | None = None) -> str:
    """``endpoint`` as a URL again, with ``port`` in place of its own if given."""
    return f"{endpoint.mode}:{endpoint.host}:{endpoint.port if port is None else port}"


class UdpLink:
    """The emulator's UDP socket and its peers.

    Not :class:`offboard.io.udp.UdpEndpoint`, on purpose: that one parses datagrams into
    pymavlink messages (the emulator needs the raw bytes, so that
    :func:`offboard.mavlink.codec.decode_datagram` can report each bad and truncated frame to
    the vehicle), keeps the 8 most recent peers for ever, and with
    ``udpout`` talks to the fixed address only. This one hands back raw datagrams, forgets a
    peer after :data:`PEER_TIMEOUT_S`, and with ``udpout`` also answers whoever sends to it.

    Args:
        endpoint: where to listen (udpin) or send (udpout), as parsed by
            :func:`offboard.io.udp.parse_url`.
        clock: wall clock for peer expiry, s.

    Raises:
        LinkError: the socket cannot be opened or bound.
    """

    def __init__(self, endpoint: UdpUrl, clock: Callable[[], float] = time.monotonic):
        self.endpoint = endpoint
        self._clock = clock
        self._peers: dict[tuple[str, int], float] = {}
        self._fixed: tuple[str, int] | None = None
        self.send_errors = 0
        try:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            if endpoint.mode == "udpin":
                self.sock.bind((endpoint.host, endpoint.port))
            else:
                self.sock.bind(("0.0.0.0", 0))
                self._fixed = (socket.gethostbyname(endpoint.host), endpoint.port)
            self.sock.setblocking(False)
        except OSError as err:
            url = url_text(endpoint)
            raise LinkError(f"cannot open {url}: {err.strerror or err}") from err

    @property
    def port(self) -> int:
        """The local port actually bound (the ephemeral one for port 0)."""
        return int(self.sock.getsockname()[1])

    @property
    def url(self) -> str:
        """The URL served, with the actual port for ``udpin``."""
        return url_text(self.endpoint, self.port if self.endpoint.mode == "udpin" else None)

    def describe(self) -> str:
        """Nothing to add for UDP."""
        return ""

    def fileno(self) -> int:
        """The socket's descriptor, for ``select``."""
        return self.sock.fileno()

    def filenos(self) -> list[int]:
        """The socket's descriptor, for ``select``."""
        return [self.sock.fileno()]

    def parse(self, data: bytes) -> ParsedDatagram:
        """One datagram (no parser state carried)."""
        return parse_datagram(data)

    def pump(self, now_s: float) -> None:
        """Nothing is paced on UDP."""

    def next_due_s(self) -> float | None:
        """Nothing is paced on UDP."""
        return None

    def receive(self) -> list[bytes]:
        """Every datagram waiting now (non-blocking); remembers senders as peers."""
        out: list[bytes] = []
        while True:
            try:
                data, address = self.sock.recvfrom(MAX_DATAGRAM_BYTES)
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionRefusedError:
                continue  # an ICMP error from an earlier send; the socket stays usable
            self._peers[(address[0], int(address[1]))] = self._clock()
            out.append(data)

    def send(self, frame: bytes) -> None:
        """Send one frame to the fixed destination (udpout) or to every live peer (udpin)."""
        now = self._clock()
        targets = [self._fixed] if self._fixed is not None else []
        targets += [a for a, seen in self._peers.items() if now - seen < PEER_TIMEOUT_S]
        for address in dict.fromkeys(targets):
            try:
                self.sock.sendto(frame, address)
            except OSError:
                self.send_errors += 1

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


class Emulator:
    """The vehicle on a link (UDP, a TCP server, a pty or a serial device), in real time or
    lockstep.

    Args:
        config: the flight configuration (``vehicle``, ``mpc.period_s``,
            ``daemon.motor_channels``).
        emulator: the emulator's configuration (default: the built-in defaults).
        url: override of ``emulator.listen_url``.
        lockstep: override of ``emulator.clock``.
        recorder: called with every physics step (the CSV log).
        on_text: called with the sim time (s) and every STATUSTEXT the vehicle sends (before
            the link's faults: a dropped datagram is still reported here).
        pty_link: with a ``pty:`` URL, where to put a symlink to the pty's slave.
        signing: MAVLink 2 signing on the link (the same rules as the daemon's,
            :mod:`offboard.io.link_signing`); None: off.

    Raises:
        LinkError: the URL is malformed or the socket cannot be bound.
    """

    def __init__(
        self,
        config: Config,
        emulator: EmulatorConfig | None = None,
        *,
        url: str | None = None,
        lockstep: bool | None = None,
        recorder: Callable[[StepRecord], None] | None = None,
        on_text: Callable[[float, StatusText], None] | None = None,
        pty_link: Path | None = None,
        signing: LinkSigning | None = None,
    ):
        self.config = config
        self.signing = signing
        """MAVLink 2 signing on the link (None: off): everything sent is signed, and only
        frames signed with its key (or on its allow-list) reach the vehicle."""
        self.counters = LinkCounters()
        """The link's signing counters (``rx_unsigned``, ``rx_bad_signature``, ...)."""
        self._on_text = on_text
        self.emulator_config = emu = EmulatorConfig() if emulator is None else emulator
        self.settings = VehicleSettings.from_config(config, emu, lockstep=lockstep)
        self.vehicle = build_vehicle(config, emu, self.settings, recorder)
        self.endpoint = parse_link_url(url or emu.listen_url, SERVER_FORMS)
        self.link = open_link(self.endpoint, pty_link)
        self.encoder = Encoder(self.settings.system_id, self.settings.component_id)
        self._stop = threading.Event()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self.overruns = 0
        """Real time: stalls longer than MAX_CATCH_UP_S that were skipped."""
        if self.settings.lockstep and (emu.link_jitter_max_s > 0 or emu.uplink_jitter_max_s > 0):
            raise ConfigError(
                "link jitter needs the real-time clock (lockstep has no wall-clock timing to"
                " disturb; loss works there)",
                key="link_jitter_max_s",
            )
        self.downlink = FaultyQueue(LinkFaults(emu.link_loss, emu.link_jitter_max_s, emu.link_seed))
        """Datagrams to peers on their way through the downlink's faults."""
        self.uplink = FaultyQueue(
            LinkFaults(emu.uplink_loss, emu.uplink_jitter_max_s, emu.link_seed + 1)
        )
        """Datagrams from peers on their way through the uplink's faults."""

    @property
    def port(self) -> int:
        """The local UDP / TCP port (the actual one for port 0; 0 on pty and serial)."""
        return self.link.port

    @property
    def url(self) -> str:
        """The URL served, with the actual port for ``udpin`` and ``tcpin``."""
        return self.link.url

    def link_budget(self) -> str:
        """On a serial line (pty, device): the telemetry's share of its baud rate, else ''."""
        if not isinstance(self.endpoint, PtyUrl | SerialUrl):
            return ""
        emu = self.emulator_config
        return telemetry_budget(self.endpoint.baud, emu.telemetry_rate_hz, emu.esc_rate_hz)

    def summary(self) -> str:
        """One line saying what is served."""
        s, emu = self.settings, self.emulator_config
        clock = f"lockstep Ts {s.period_us / 1e6:g} s" if s.lockstep else "real time"
        start = f"hover at {emu.initial_altitude_m:g} m" if emu.initial == "hover" else "ground"
        extra = " ".join(part for part in (self.link.describe(), self.link_budget()) if part)
        return (
            f"offboard-sim: MAV_TYPE_QUADROTOR sysid {s.system_id} compid {s.component_id} "
            f"autopilot {emu.autopilot} "
            f"on {self.url} port {self.port}{' ' + extra if extra else ''}, {clock}, "
            f"start {start}, "
            f"command timeout {emu.command_timeout_s:g} s, arm stream {emu.arm_stream_s:g} s, "
            f"true vehicle: {self._differences()}"
        )

    def _differences(self) -> str:
        """How the simulated vehicle differs from the config's ("as config" if not at all)."""
        emu = self.emulator_config
        out = [
            f"{name} x{value:g}"
            for name, value in (
                ("mass", emu.mass_scale),
                ("inertia", emu.inertia_scale),
                ("b", emu.thrust_scale),
                ("d", emu.drag_scale),
            )
            if value != 1.0
        ]
        if emu.motor_max_rpm is not None:
            out.append("max rpm " + "/".join(f"{v:g}" for v in emu.motor_max_rpm))
        if emu.motor_lag_s > 0:
            out.append(f"motor lag {emu.motor_lag_s:g} s")
        if emu.input_delay_s > 0:
            out.append(f"delay {emu.input_delay_s:g} s")
        if any(emu.wind_ned_m_s) or emu.gust_std_m_s > 0:
            wind = ",".join(f"{v:g}" for v in emu.wind_ned_m_s)
            out.append(f"wind NED {wind} m/s gust std {emu.gust_std_m_s:g}")
        if emu.gusts:
            out.append(f"{len(emu.gusts)} scheduled gusts")
        for motor, at_s in emu.motor_failures:
            out.append(f"motor {motor} fails at {at_s:g} s")
        for name, faults in (("link", self.downlink.faults), ("uplink", self.uplink.faults)):
            if faults.active:
                out.append(f"{name} loss {faults.loss:g} jitter {faults.jitter_max_s * 1e3:g} ms")
        noise = (emu.noise_position_m, emu.noise_velocity_m_s, emu.noise_angle_deg)
        if any(v > 0 for v in (*noise, emu.noise_rate_deg_s)):
            out.append("sensor noise")
        return ", ".join(out) if out else "as config"

    def stop(self) -> None:
        """Ask :meth:`run` to return (thread- and signal-handler-safe)."""
        self._stop.set()
        with contextlib.suppress(OSError):  # wake-up socket full or closed: the flag will do
            self._wake_w.send(b"\x00")

    @property
    def stopping(self) -> bool:
        """Whether :meth:`stop` was called."""
        return self._stop.is_set()

    def close(self) -> None:
        """Release the sockets (after :meth:`run` has returned)."""
        self.link.close()
        self._wake_r.close()
        self._wake_w.close()

    def run(self) -> None:
        """Serve until :meth:`stop`."""
        if self.settings.lockstep:
            self._run_lockstep()
        else:
            self._run_realtime()

    # ------------------------------------------------------------------ plumbing
    def _drain(self) -> list[Outbound]:
        """What the vehicle has to say; its STATUSTEXTs also go to ``on_text``."""
        messages = self.vehicle.drain()
        if self._on_text is not None:
            time_s = self.vehicle.time_us * 1e-6
            for message in messages:
                if isinstance(message, StatusText):
                    self._on_text(time_s, message)
        return messages

    def _flush(self) -> None:
        """Send what the vehicle has to say, through the downlink's faults."""
        downlink = self.downlink
        frames = [f for f in map(self._frame, self._drain()) if f is not None]
        if not downlink.faults.active:
            for frame in frames:
                self.link.send(frame)
            self.link.pump(time.monotonic())
            return
        now = time.monotonic()
        for frame in frames:
            downlink.offer(frame, now)
        for frame in downlink.due(now):
            self.link.send(frame)
        self.link.pump(now)

    def _frame(self, message: Outbound) -> bytes | None:
        """One message packed, and signed when signing is on (None: it cannot be)."""
        frame = self.encoder.pack(message)
        if self.signing is None:
            return frame
        return sign_out(self.signing, frame, self.counters)

    def _wait(self, timeout_s: float, watch_link: bool = True) -> bool:
        """Sleep until a datagram (if ``watch_link``), a stop request, a faulty link's next
        due datagram or the timeout, s; True if data is waiting (or a delayed datagram is
        due)."""
        link_fds, wake_fd = self.link.filenos(), self._wake_r.fileno()
        dues = [q.next_due_s() for q in (self.downlink, self.uplink)]
        due_s = min((d for d in dues if d is not None), default=None)
        paced_s = self.link.next_due_s()  # a paced serial line's next frame
        wake_s = min((d for d in (due_s, paced_s) if d is not None), default=None)
        if wake_s is not None:
            timeout_s = min(timeout_s, wake_s - time.monotonic())
        fds = [*link_fds, wake_fd] if watch_link else [wake_fd]
        readable, _, _ = select.select(fds, [], [], max(0.0, timeout_s))
        if wake_fd in readable:
            with contextlib.suppress(BlockingIOError):  # drained already: the flag counts
                self._wake_r.recv(64)
        return any(fd in readable for fd in link_fds) or due_s is not None or paced_s is not None

    def _received(self) -> list[bytes]:
        """The datagrams that reach the vehicle now: waiting ones through the uplink's faults."""
        uplink = self.uplink
        if not uplink.faults.active:
            return self.link.receive()
        now = time.monotonic()
        for datagram in self.link.receive():
            uplink.offer(datagram, now)
        return uplink.due(now)

    def _receive(self) -> bool:
        """Handle every datagram that reaches the vehicle now (and send what is due); True if
        one carried the lockstep command."""
        matched = False
        for datagram in self._received():
            parsed = self.link.parse(datagram)
            if self.signing is not None:
                admitted = admit(self.signing, parsed.messages, self.counters)
                parsed = ParsedDatagram(tuple(admitted), parsed.bad)
            for message in decode_parsed(parsed, VEHICLE_INPUTS):
                matched = self.vehicle.handle(message) or matched
        self._flush()
        return matched

    # ------------------------------------------------------------------ clocks
    def _run_realtime(self) -> None:
        vehicle = self.vehicle
        step_us = self.settings.physics_step_us
        start = time.monotonic()
        vehicle.periodic(vehicle.time_us)
        self._flush()
        while not self.stopping:
            target_us = int((time.monotonic() - start) * 1e6)
            if target_us - vehicle.time_us > MAX_CATCH_UP_S * 1e6:
                self.overruns += 1
                start += (target_us - vehicle.time_us) * 1e-6
                target_us = vehicle.time_us
            stepped = False
            while vehicle.time_us + step_us <= target_us:
                vehicle.step(step_us)
                vehicle.periodic(vehicle.time_us)
                stepped = True
            if stepped:
                # At a step boundary, after the step it ends: a command read now acts from
                # here on, never over the step during which it arrived.
                self._receive()
            else:
                self._flush()
            wake_us = vehicle.time_us + step_us
            due_us = vehicle.next_due_us()
            if due_us is not None:
                wake_us = min(wake_us, due_us)
            self._wait(start + wake_us * 1e-6 - time.monotonic(), watch_link=False)

    def _run_lockstep(self) -> None:
        vehicle = self.vehicle
        emu = self.emulator_config
        wall_start = time.monotonic()

        def wall_us() -> int:
            return int((time.monotonic() - wall_start) * 1e6)

        while not self.stopping:
            vehicle.publish_state()
            vehicle.periodic(wall_us())
            self._flush()
            now = time.monotonic()
            deadline = now + emu.lockstep_timeout_s
            resend_at = now + emu.lockstep_resend_s
            matched = False
            while not matched and not self.stopping:
                now = time.monotonic()
                if now >= deadline:
                    vehicle.lockstep_timeout()
                    break
                if now >= resend_at:
                    vehicle.publish_state()
                    resend_at = now + emu.lockstep_resend_s
                vehicle.periodic(wall_us())
                self._flush()
                wake = min(deadline, resend_at)
                due_us = vehicle.next_due_us()
                if due_us is not None:
                    wake = min(wake, wall_start + due_us * 1e-6)
                if self._wait(wake - time.monotonic()):
                    matched = self._receive()
            if not self.stopping:
                vehicle.step(self.settings.period_us)


def open_link(endpoint: LinkUrl, pty_link: Path | None = None) -> EmulatorLink:
    """The emulator's link for a parsed server URL.

    Raises:
        LinkError: it cannot be opened (or ``tcp:``, a client form, was given).
    """
    if isinstance(endpoint, UdpUrl):
        return UdpLink(endpoint)
    if isinstance(endpoint, TcpUrl):
        if endpoint.mode != "tcpin":
            raise LinkError(f"{endpoint}: the emulator serves tcpin:HOST:PORT, it is no client")
        return TcpServerLink(endpoint)
    if isinstance(endpoint, PtyUrl):
        return PtyLink(endpoint, pty_link)
    return SerialDeviceLink(endpoint)


__all__ = ["Emulator", "UdpLink", "open_link", "url_text"]
