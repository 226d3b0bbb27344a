"""End to end, in real time (issue 12): the daemon stopped in flight, killed and restarted, and
started against nothing. ``offboard-sim`` and ``offboard run`` run as processes over UDP
loopback on ephemeral ports; the operator's side is the daemon's GCS link
(:class:`~offboard.operator.link.GroundLink`, :class:`~offboard.mission.client.MissionClient`).

* SIGTERM in flight: the vehicle gets ``session.stop_action`` (land: it lands and disarms by
  itself; hold: it holds by itself, armed and airborne after the daemon is gone), the GCS
  gets the session's STATUSTEXTs, and the daemon exits within 2 s of the signal.
* ``kill -9`` mid-mission and a restart within 3 s: the vehicle's command-loss failsafe fires
  in the gap, the new daemon takes it back (DO_SET_MODE offboard) holding where it stops (its
  first reference is the braking point, no jump), then resumes the mission
  (``mission.resume_on_restart: true``) or holds with the mission kept (``false``).
* ``offboard run`` against a port nobody answers: it says what it waits for, and with
  ``--vehicle-timeout`` gives up with exit code 3.

Every wait is bounded and waits on an event: a log line (the daemon's JSON lines on stderr,
the emulator's ``offboard-sim: t 12.340 s INFO: ...`` lines), a MAVLink message, a flight-log
row or a process exit. Figures are printed (``pytest -s``).
"""

from __future__ import annotations

import csv
import json
import math
import queue
import re
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

from offboard.core.session.modes import (
    SESSION_MODE_NUMBERS,
    SessionState,
    session_state_from_mode,
)
from offboard.mavlink.generic_autopilot import GenericMode, generic_mode_name
from offboard.mavlink.messages.enums import MAV_CMD_MISSION_START, MAV_MODE_FLAG_SAFETY_ARMED
from offboard.mission.client import CommandFailedError, MissionClient
from offboard.mission.files import load_items
from offboard.operator.link import GroundLink
from offboard.operator.telemetry import Telemetry
from sim.trials import free_udp_port
from tests.loop_harness import (
    LineStream,
    Proc,
    json_event,
    read_flight_log,
    start_daemon,
    start_emulator,
    write_config,
)

ROOT = Path(__file__).resolve().parents[1]
SQUARE = ROOT / "config" / "missions" / "square.yaml"
STOP_EXIT_LIMIT_S = 2.0
"""The daemon exits within this long of SIGTERM (issue 12), s."""
RESTART_WITHIN_S = 3.0
"""The killed daemon is started again within this long, s."""
CRASH_LIMIT_M_S = 1.0
"""The emulator's ``max_touchdown_speed_m_s`` (sim/emulator.yaml): faster is a crash."""
DESCENT_M_S = 0.7
"""The emulator's ``land_descent_m_s``."""
START_ALTITUDE_M = 10.0
"""The emulator's hover start."""
BRAKE_ACCEL_M_S2 = 0.5
"""``mission.horizontal_accel_m_s2`` (the default): the session's hold brakes at it."""
BRAKE_MARGIN_M = 0.3
"""Allowed offset of the first reference after a restart beyond the braking distance, m."""
VEHICLE_TIMEOUT_S = 6.0
EXIT_NO_VEHICLE = 3
MISSION_STATE_COMPLETE = 5
MAV_RESULT_TEMPORARILY_REJECTED = 1
MISSION_KEPT = "mission kept, not resumed (resume_on_restart)"

_EMULATOR_LINE = re.compile(r"^offboard-sim: t (\d+\.\d+) s (\w+): (.*)$")
_TOUCHDOWN = re.compile(r"^touchdown (\d+\.\d+) m/s$")


# ---------------------------------------------------------------------------------- plumbing
@pytest.fixture
def procs() -> Iterator[list[Proc]]:
    """Processes to clean up whatever happens."""
    started: list[Proc] = []
    yield started
    for proc in started:
        proc.stop(5.0)


def drain(stream: LineStream) -> None:
    """Move every line the stream's reader thread has queued into ``stream.seen``."""
    while True:
        try:
            line = stream.lines.get_nowait()
        except queue.Empty:
            return
        if line is not None:
            stream.seen.append(line)


def wait_until(
    done: Callable[[], bool],
    timeout_s: float,
    what: str,
    link: GroundLink | None = None,
    streams: Sequence[LineStream] = (),
) -> float:
    """Read the link (its select wakes on each datagram) and the streams until ``done()``;
    returns the monotonic time it held. Fails after ``timeout_s`` naming ``what``."""
    deadline = time.monotonic() + timeout_s
    while True:
        for stream in streams:
            drain(stream)
        if done():
            return time.monotonic()
        now = time.monotonic()
        if now >= deadline:
            tails = "\n".join(line for s in streams for line in s.seen[-12:])
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}\n{tails}")
        if link is not None:
            link.poll(min(deadline, now + 0.05))
        elif streams:  # block on the first stream (a line, or the slice passes)
            try:
                line = streams[0].lines.get(timeout=min(0.05, deadline - now))
            except queue.Empty:
                continue
            if line is not None:
                streams[0].seen.append(line)


def first_line(stream: LineStream, predicate: Callable[[str], bool], since: int = 0) -> str | None:
    """The first line of ``stream.seen[since:]`` for which ``predicate`` holds, or None."""
    return next((line for line in stream.seen[since:] if predicate(line)), None)


def wait_for_line(
    stream: LineStream,
    predicate: Callable[[str], bool],
    timeout_s: float,
    what: str,
    link: GroundLink | None = None,
    others: Sequence[LineStream] = (),
) -> str:
    """The first line of ``stream`` (seen or to come) for which ``predicate`` holds."""
    wait_until(
        lambda: first_line(stream, predicate) is not None, timeout_s, what, link, (stream, *others)
    )
    line = first_line(stream, predicate)
    assert line is not None
    return line


def daemon_event(msg: str, **fields: Any) -> Callable[[str], bool]:
    """Predicate: a daemon JSON log line with this ``msg`` and these fields."""

    def check(line: str) -> bool:
        event = json_event(line) or {}
        return event.get("msg") == msg and all(event.get(k) == v for k, v in fields.items())

    return check


def mission_text(prefix: str) -> Callable[[str], bool]:
    """Predicate: the daemon logged a mission STATUSTEXT starting with ``prefix``."""

    def check(line: str) -> bool:
        event = json_event(line) or {}
        return event.get("msg") == "mission statustext" and str(event.get("text")).startswith(
            prefix
        )

    return check


def emulator_texts(stream: LineStream, since: int = 0) -> list[tuple[float, str, str]]:
    """The emulator's STATUSTEXT lines in ``stream.seen[since:]``: (sim time s, severity,
    text)."""
    out = []
    for line in stream.seen[since:]:
        m = _EMULATOR_LINE.match(line)
        if m:
            out.append((float(m.group(1)), m.group(2), m.group(3)))
    return out


def emulator_said(stream: LineStream, text: str, since: int = 0) -> Callable[[], bool]:
    """Condition: the emulator printed a STATUSTEXT starting with ``text`` (after ``since``)."""
    return lambda: any(t.startswith(text) for _, _, t in emulator_texts(stream, since))


def texts_from(telemetry: Telemetry, sender: str, since: int = 0) -> list[str]:
    """The STATUSTEXTs heard on the GCS link from ``sender`` ('daemon' or 'vehicle')."""
    return [t.text for t in telemetry.texts[since:] if t.sender == sender]


def horizontal_speed_m_s(telemetry: Telemetry) -> float:
    """Horizontal speed of the last relayed LOCAL_POSITION_NED, m/s (0 before one)."""
    heard = telemetry.position
    return 0.0 if heard is None else math.hypot(heard.value.vx_m_s, heard.value.vy_m_s)


def commanded_ticks(log_dir: Path) -> int:
    """Rows of the daemon's flight log (flushed per tick) whose tick sent a command."""
    paths = sorted(log_dir.glob("flight-*.csv"))
    if not paths:
        return 0
    with paths[-1].open(encoding="utf-8", newline="") as handle:
        return sum(r.get("verdict") == "command" for r in csv.DictReader(handle))


def flight_config(tmp_path: Path, gcs_port: int, **sections: dict[str, Any]) -> Path:
    """A real-time daemon config: GCS link on ``gcs_port``, the mission store in tmp_path."""
    base: dict[str, Any] = {
        "daemon": {"clock": "realtime"},
        "link": {"gcs_url": f"udpin:127.0.0.1:{gcs_port}"},
        "mission": {"storage_path": str(tmp_path / "mission.json")},
    }
    for key, value in sections.items():
        base.setdefault(key, {}).update(value)
    return write_config(tmp_path / "offboard.yaml", base)


class ExitWatch:
    """When a process exited (monotonic s) and its code: a thread blocked in ``wait``."""

    def __init__(self, proc: Proc) -> None:
        self.exited_s: float | None = None
        self.code: int | None = None
        self._popen = proc.popen
        self._thread = threading.Thread(target=self._wait, daemon=True)
        self._thread.start()

    def _wait(self) -> None:
        code = self._popen.wait()
        self.exited_s = time.monotonic()
        self.code = code

    def done(self) -> bool:
        """Whether the process has exited (and its exit time is known)."""
        return self.code is not None


def fly_from_hover(
    procs: list[Proc], config: Path, log_dir: Path, link: GroundLink
) -> tuple[Proc, int, Proc]:
    """The emulator hovering at 10 m (frozen until armed) and a daemon (``--arm``) that arms
    it and flies the configured hold; returns them and the emulator's port once the vehicle
    follows the daemon's commands."""
    emulator, port = start_emulator(lockstep=False)
    procs.append(emulator)
    daemon = start_daemon(config, port, log_dir, extra=("--max-wall", "120"))
    procs.append(daemon)
    link.heartbeat()
    wait_for_line(
        daemon.stderr,
        daemon_event("session", to="reference"),
        30.0,
        "the daemon to arm and fly the configured reference",
        link,
        (emulator.stderr,),
    )
    wait_until(
        emulator_said(emulator.stderr, "offboard motor commands flowing"),
        5.0,
        "the vehicle to follow the daemon's commands",
        link,
        (emulator.stderr, daemon.stderr),
    )
    return emulator, port, daemon


# ---------------------------------------------------------------------------------- SIGTERM
@pytest.mark.parametrize("stop_action", ["land", "hold"])
def test_sigterm_in_flight_gives_the_vehicle_the_stop_action(
    tmp_path: Path, procs: list[Proc], stop_action: str
) -> None:
    gcs_port = free_udp_port()
    session = {} if stop_action == "land" else {"session": {"stop_action": stop_action}}
    config = flight_config(tmp_path, gcs_port, **session)  # land: the default
    log_dir = tmp_path / "logs"
    with GroundLink(f"udpout:127.0.0.1:{gcs_port}") as link:
        emulator, port, daemon = fly_from_hover(procs, config, log_dir, link)
        streams = (emulator.stderr, daemon.stderr)
        wait_until(lambda: commanded_ticks(log_dir) >= 20, 10.0, "a second flown", link, streams)
        texts_before = len(link.telemetry.texts)
        emulator_before = len(emulator.stderr.seen)
        exit_watch = ExitWatch(daemon)
        signalled_s = time.monotonic()
        daemon.popen.send_signal(signal.SIGTERM)
        wait_until(exit_watch.done, 10.0, "the daemon to exit", link, streams)
        assert exit_watch.exited_s is not None
        exit_s = exit_watch.exited_s - signalled_s
        link.listen(link.now() + 0.1)  # what was still on its way
        daemon_texts = texts_from(link.telemetry, "daemon", texts_before)
        vehicle_texts = texts_from(link.telemetry, "vehicle", texts_before)
    drain(daemon.stderr)
    mode = f"mode {stop_action}"
    wait_until(emulator_said(emulator.stderr, mode, emulator_before), 5.0, mode, streams=streams)
    print(
        f"\nSIGTERM in flight, stop_action {stop_action}: the daemon exited "
        f"{exit_s * 1000:.0f} ms after the signal (code {exit_watch.code}); GCS texts from "
        f"the daemon {daemon_texts}, from the vehicle {vehicle_texts}"
    )
    assert exit_watch.code == 0
    assert exit_s <= STOP_EXIT_LIMIT_S
    # What the session tells the GCS: the stop action, then the vehicle's answer.
    assert f"offboard stopping: vehicle to {stop_action}" in daemon_texts
    answer = "vehicle lands by itself" if stop_action == "land" else "vehicle holds by itself"
    assert answer in daemon_texts
    assert daemon_texts.index(answer) > daemon_texts.index(
        f"offboard stopping: vehicle to {stop_action}"
    )
    assert mode in vehicle_texts  # relayed before the daemon went
    commands = [
        e for e in map(json_event, daemon.stderr.seen) if e and e["msg"] == "vehicle command"
    ]
    assert commands[-1]["for"] == stop_action
    entered_t = next(t for t, _, text in emulator_texts(emulator.stderr) if text == mode)
    if stop_action == "land":
        check_lands_by_itself(emulator, emulator_before, entered_t)
    else:
        check_holds_by_itself(emulator, port, exit_watch.exited_s)
    drain(emulator.stderr)
    said = [text for _, _, text in emulator_texts(emulator.stderr)]
    assert not any("FAILSAFE" in text or "CRASH" in text for text in said)


def check_lands_by_itself(emulator: Proc, since: int, entered_t: float) -> None:
    """The vehicle lands and disarms by itself, below the crash limit, at its descent rate."""
    wait_until(
        emulator_said(emulator.stderr, "landed, disarmed", since),
        START_ALTITUDE_M / DESCENT_M_S + 10.0,
        "the vehicle to land and disarm by itself",
        streams=(emulator.stderr,),
    )
    after = emulator_texts(emulator.stderr, since)
    touchdowns = [float(m.group(1)) for _, _, text in after if (m := _TOUCHDOWN.match(text))]
    landed_t = next(t for t, _, text in after if text == "landed, disarmed")
    print(
        f"landed by itself: mode land at sim t {entered_t:.2f} s, landed and disarmed at "
        f"{landed_t:.2f} s ({landed_t - entered_t:.1f} s from 10 m), touchdown "
        f"{touchdowns[0] if touchdowns else None} m/s (crash limit {CRASH_LIMIT_M_S} m/s)"
    )
    assert len(touchdowns) == 1
    assert 0.0 < touchdowns[0] < CRASH_LIMIT_M_S
    nominal_s = START_ALTITUDE_M / DESCENT_M_S
    assert nominal_s - 2.0 < landed_t - entered_t < nominal_s + 5.0


def check_holds_by_itself(emulator: Proc, port: int, exited_s: float | None) -> None:
    """Asked of the vehicle itself once the daemon is gone: hold, armed, airborne, in place."""
    assert exited_s is not None
    with GroundLink(f"udpout:127.0.0.1:{port}") as direct:  # the vehicle answers any peer
        direct.heartbeat()
        t = direct.telemetry
        wait_until(
            lambda: t.vehicle_heartbeat is not None and t.position is not None,
            5.0,
            "the vehicle's own telemetry",
            direct,
        )
        assert t.position is not None
        start = t.position
        wait_until(
            lambda: t.position is not None and t.position.at_s >= start.at_s + 4.0,
            6.0,
            "4 s more of the vehicle's position",
            direct,
        )
        beat, end = t.vehicle_heartbeat, t.position
        assert beat is not None
        since_exit_s = end.at_s - exited_s
    drift_m = math.dist(
        (start.value.x_m, start.value.y_m, start.value.z_m),
        (end.value.x_m, end.value.y_m, end.value.z_m),
    )
    armed = bool(beat.value.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
    print(
        f"held by itself: {since_exit_s:.1f} s after the daemon exited the vehicle is in mode "
        f"{generic_mode_name(beat.value.custom_mode)}, armed {armed}, at "
        f"{-end.value.z_m:.2f} m, moved {drift_m * 100:.1f} cm in the last 4 s"
    )
    assert beat.value.custom_mode == GenericMode.HOLD
    assert armed
    assert -end.value.z_m > START_ALTITUDE_M - 1.0
    assert drift_m < 0.5
    assert since_exit_s >= 4.0


# ---------------------------------------------------------------------------------- kill -9
def start_mission(gcs: MissionClient, timeout_s: float) -> None:
    """MISSION_START, repeated while the daemon answers 'not yet' (TEMPORARILY_REJECTED)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            gcs.command(MAV_CMD_MISSION_START, [0, 0])
            return
        except CommandFailedError as err:
            if err.result != MAV_RESULT_TEMPORARILY_REJECTED or time.monotonic() > deadline:
                raise
        gcs.link.listen(gcs.link.now() + 0.2)


def ned(row: dict[str, str], prefix: str = "") -> tuple[float, float, float]:
    """(north, east, down) of a flight-log row, m (``prefix`` 'ref_': its reference)."""
    north, east, down = (float(row[f"{prefix}{axis}_m"]) for axis in ("north", "east", "down"))
    return north, east, down


@pytest.mark.parametrize("resume", [True, False], ids=["resume", "hold"])
def test_kill_mid_mission_and_restart_takes_the_vehicle_back(
    tmp_path: Path, procs: list[Proc], resume: bool
) -> None:
    gcs_port = free_udp_port()
    config = flight_config(tmp_path, gcs_port, mission={"resume_on_restart": resume})
    square = load_items(SQUARE)
    store = tmp_path / "mission.json"
    with MissionClient(f"udpout:127.0.0.1:{gcs_port}", timeout_s=0.5, retries=10) as gcs:
        link, t = gcs.link, gcs.telemetry
        emulator, port, first = fly_from_hover(procs, config, tmp_path / "logs1", link)
        gcs.upload(square)
        start_mission(gcs, 20.0)
        streams = (emulator.stderr, first.stderr)
        # Kill it at speed on the second leg (item 0 reached, on its way to item 1).
        wait_until(lambda: 0 in gcs.reached, 30.0, "item 0 reached", link, streams)
        wait_until(
            lambda: horizontal_speed_m_s(t) > 0.8, 15.0, "speed on the second leg", link, streams
        )
        killed_at_m_s = horizontal_speed_m_s(t)
        stored = store.read_text(encoding="utf-8")
        emulator_before = len(emulator.stderr.seen)
        first.popen.send_signal(signal.SIGKILL)
        killed_s = time.monotonic()
        assert first.popen.wait(5.0) == -signal.SIGKILL
        failsafe_s = wait_until(
            emulator_said(emulator.stderr, "FAILSAFE: no command", emulator_before),
            3.0,
            "the vehicle's command-loss failsafe",
            link,
            (emulator.stderr,),
        )
        second = start_daemon(config, port, tmp_path / "logs2", extra=("--max-wall", "120"))
        restarted_s = time.monotonic()
        procs.append(second)
        streams = (emulator.stderr, second.stderr)
        reached_before, texts_before = len(gcs.reached), len(t.texts)
        wait_for_line(
            second.stderr,
            daemon_event("session", to="hold"),
            20.0,
            "the restarted daemon to take the vehicle back",
            link,
            (emulator.stderr,),
        )
        offboard_s = wait_until(
            emulator_said(emulator.stderr, "mode offboard", emulator_before),
            5.0,
            "the vehicle back in offboard",
            link,
            streams,
        )
        # (The texts are taken from the daemon's log: the new daemon sends them as it takes
        # the vehicle back, before this ground station's next HEARTBEAT makes it a peer.)
        if resume:
            line = wait_for_line(
                second.stderr, mission_text("Mission resumed at item"), 5.0, "resumed", link
            )
            resumed_at = int(str((json_event(line) or {})["text"]).rsplit(" ", 1)[1])
            wait_until(
                lambda: (
                    t.mission is not None
                    and t.mission.value.mission_state == MISSION_STATE_COMPLETE
                ),
                45.0,
                "the resumed mission to complete",
                link,
                streams,
            )
        else:
            kept_s = wait_until(
                lambda: (
                    first_line(second.stderr, daemon_event("statustext", text=MISSION_KEPT))
                    is not None
                ),
                5.0,
                "the mission kept, not resumed",
                link,
                streams,
            )
            # Still holding two seconds later (the daemon's HEARTBEAT carries its session).
            wait_until(
                lambda: t.daemon_heartbeat is not None and t.daemon_heartbeat.at_s >= kept_s + 2.0,
                4.0,
                "the daemon's HEARTBEAT 2 s on",
                link,
                streams,
            )
            beat = t.daemon_heartbeat
            assert beat is not None
            status = gcs.status()
            downloaded = gcs.download()
        reached_after = gcs.reached[reached_before:]
        daemon_texts = texts_from(t, "daemon", texts_before)
    second.stop(10.0)
    drain(emulator.stderr)
    vehicle_said = [text for _, _, text in emulator_texts(emulator.stderr, emulator_before)]
    # The first commanded tick of the new run holds where the vehicle stops: no jump.
    row = next(r for r in read_flight_log(tmp_path / "logs2") if r["verdict"] == "command")
    speed_m_s = math.hypot(*(float(row[k]) for k in ("vn_m_s", "ve_m_s", "vd_m_s")))
    braking_m = speed_m_s * speed_m_s / (2.0 * BRAKE_ACCEL_M_S2)
    offset_m = math.dist(ned(row), ned(row, "ref_"))
    print(
        f"\nkill -9 mid-mission ({'resume' if resume else 'hold'}): killed at "
        f"{killed_at_m_s:.2f} m/s; vehicle failsafe {failsafe_s - killed_s:.2f} s after the "
        f"kill, restart {restarted_s - killed_s:.2f} s after it, vehicle back in offboard "
        f"{offboard_s - killed_s:.2f} s after it; first commanded tick: speed "
        f"{speed_m_s:.2f} m/s, reference {offset_m:.3f} m from the vehicle (braking distance "
        f"{braking_m:.3f} m, session {row['session']}); the vehicle said {vehicle_said}; "
        f"GCS texts from the daemon {daemon_texts}"
    )
    assert restarted_s - killed_s <= RESTART_WITHIN_S
    assert offset_m <= braking_m + BRAKE_MARGIN_M
    # That tick flies the take-over's hold (its row may already name the mission it resumed).
    assert row["session"] == "hold" or (resume and row["session"] == "mission")
    failsafe_at = next(i for i, s in enumerate(vehicle_said) if s.startswith("FAILSAFE"))
    assert vehicle_said.index("mode offboard") > failsafe_at
    assert not any(
        "CRASH" in s or s.startswith(("touchdown", "mode offboard denied")) for s in vehicle_said
    )
    assert store.read_text(encoding="utf-8") == stored  # nothing lost
    assert len(json.loads(stored)["items"]) == len(square)
    if resume:
        print(f"resumed at item {resumed_at}, then reached {reached_after}")
        assert resumed_at == 1
        assert reached_after == list(range(resumed_at, len(square)))
    else:
        print(
            f"held: session {session_state_from_mode(beat.value.custom_mode)} (custom_mode "
            f"{beat.value.custom_mode:#x}), mission {status.total} items, "
            f"state {status.mission_state}; downloaded {len(downloaded)} items; reached "
            f"{reached_after}"
        )
        assert session_state_from_mode(beat.value.custom_mode) is SessionState.HOLD
        assert beat.value.custom_mode & 0xFFFF == SESSION_MODE_NUMBERS[SessionState.HOLD]
        assert status.total == len(square)
        assert all(a.same_content(b) for a, b in zip(square, downloaded, strict=True))
        assert reached_after == []


# ---------------------------------------------------------------------------------- nothing
def test_run_against_nothing_says_so_and_gives_up(tmp_path: Path, procs: list[Proc]) -> None:
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # bound, never answers
    silent.bind(("127.0.0.1", 0))
    silent.setblocking(False)
    port = silent.getsockname()[1]
    url = f"udpout:127.0.0.1:{port}"
    config = write_config(
        tmp_path / "offboard.yaml",
        {"link": {"gcs_url": "none"}, "mission": {"storage_path": str(tmp_path / "m.json")}},
    )
    try:
        launched_s = time.monotonic()
        daemon = start_daemon(
            config,
            port,
            tmp_path / "logs",
            extra=("--no-arm", "--vehicle-timeout", str(VEHICLE_TIMEOUT_S)),
        )
        procs.append(daemon)
        exit_watch = ExitWatch(daemon)
        wait_for_line(daemon.stderr, daemon_event("starting"), 10.0, "the daemon's start")
        started_s = time.monotonic()
        waiting = wait_for_line(
            daemon.stderr,
            lambda s: (
                f"waiting for the vehicle at {url} (" in str((json_event(s) or {}).get("msg"))
            ),
            5.0,
            "the waiting line",
        )
        waiting_s = time.monotonic()
        wait_until(exit_watch.done, 15.0, "the daemon to give up", streams=(daemon.stderr,))
        assert exit_watch.exited_s is not None
        drain(daemon.stderr)
        datagrams = 0
        while True:
            try:
                silent.recv(4096)
            except BlockingIOError:
                break
            datagrams += 1
    finally:
        silent.close()
    event = json_event(waiting) or {}
    gave_up = first_line(daemon.stderr, daemon_event("no vehicle"))
    summary = json.loads(daemon.stdout.wait_for(lambda s: s.startswith("{"), 5.0))
    print(
        f"\nagainst nothing: started {started_s - launched_s:.2f} s after launch; "
        f"'{event.get('msg')}' {waiting_s - started_s:.2f} s after the start "
        f"({waiting_s - launched_s:.2f} s after launch); exit code {exit_watch.code} "
        f"{exit_watch.exited_s - started_s:.2f} s after the start; {datagrams} datagrams "
        f"went to the silent port; exit reason {summary['exit_reason']}"
    )
    assert waiting_s - launched_s <= 5.0
    assert event["level"] == "warning"
    assert event["url"] == url
    assert exit_watch.code == EXIT_NO_VEHICLE
    assert VEHICLE_TIMEOUT_S - 0.2 <= exit_watch.exited_s - started_s <= VEHICLE_TIMEOUT_S + 2.0
    assert gave_up is not None
    assert (json_event(gave_up) or {}).get("after_s") == VEHICLE_TIMEOUT_S
    assert summary["exit_reason"] == "no_vehicle"
    assert datagrams > 0  # it did talk first, to the port it names
