"""The daemon flying the emulator as real processes over TCP and over a pty pair at 921600
baud, and coming back after the link goes away.

* Lockstep flights are deterministic in sim time, so the same flight over TCP and over the pty
  must be the flight over UDP, sample for sample: the stream framing loses, adds and reorders
  nothing.
* A real-time hover over the pty: the serial pacing (921600 baud, 10 bits a byte) lets all the
  telemetry through, and the daemon commands on every tick.
* Reconnection: the emulator is killed mid-run (its TCP server, or its pty master, goes away)
  and started again; the daemon reports the drop once, reconnects within a bounded time and
  sees the vehicle again (its restart: time_boot_ms starts over).

Every wait reads the processes' output through ``select`` with a deadline.
"""

from __future__ import annotations

import dataclasses
import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from offboard.config import Config
from offboard.config.schema import StepConfig
from offboard.io.flightlog import read_flight_log
from offboard.io.stream import RETRY_S
from offboard.threads import single_threaded_environment
from offboard_tools.sitl import (
    SitlLink,
    SitlResult,
    daemon_vehicle_url,
    emulator_listen,
    fly_sitl,
    write_config,
)

FLIGHT_S = 12.0
"""Lockstep flight time of each link's flight, s (about 2 s of wall time)."""


def _step_config() -> Config:
    base = Config()
    return base.replace(
        reference=dataclasses.replace(
            base.reference,
            kind="steps",
            position_m=(0.0, 0.0, 10.0),
            steps=(StepConfig(1.0, "x", 2.0),),
        )
    )


def _trajectory(result: SitlResult) -> list[tuple[str, ...]]:
    keys = ("t_s", "x_m", "y_m", "z_m", "roll_deg", "pitch_deg", "rung")
    rows = read_flight_log(result.flight_log)
    present = [k for k in keys if k in rows[0]]
    # The idle ticks logged at t = 0 while the daemon waits for the arm ACK are as many as the wall
    # time that wait took (the emulator re-sends its state every 0.25 s of wall time): not part of
    # the flight. Every row from the first commanded tick on must match.
    first = next(i for i, r in enumerate(rows) if str(r["rung"]) != "none" or float(r["t_s"]) > 0)
    return [tuple(str(r[k]) for k in present) for r in rows[first:]]


@pytest.fixture(scope="module")
def udp_flight(tmp_path_factory: pytest.TempPathFactory) -> SitlResult:
    work = tmp_path_factory.mktemp("udp")
    return fly_sitl(_step_config(), FLIGHT_S, workdir=work, after_s=0.0, timeout_s=60, link="udp")


@pytest.mark.parametrize("link", ["tcp", "pty"])
def test_lockstep_flight_over_a_stream_is_the_udp_flight(
    link: SitlLink, udp_flight: SitlResult, tmp_path: Path
) -> None:
    started = time.monotonic()
    result = fly_sitl(
        _step_config(), FLIGHT_S, workdir=tmp_path, after_s=0.0, timeout_s=60, link=link
    )
    wall_s = time.monotonic() - started
    s = result.summary
    print(
        f"\n{link}: {wall_s:.2f} s wall for {FLIGHT_S:g} s, latency p50 {s['latency_p50_ms']} "
        f"p99 {s['latency_p99_ms']} ms, udp p99 {udp_flight.summary['latency_p99_ms']} ms"
    )
    assert s["commanded_ticks"] == udp_flight.summary["commanded_ticks"]
    assert s["commanded_ticks"] >= 0.95 * FLIGHT_S / 0.05
    assert s["rx_bad"] == 0
    # (a command re-sent because the emulator re-sent a state after 0.25 s of wall time, as the
    # lockstep protocol does when this loaded machine stalls, changes nothing in the flight)
    assert s["resent_commands"] <= 2
    assert _trajectory(result) == _trajectory(udp_flight)
    final = result.metrics["final_position_m"]
    assert abs(final[0] - 2.0) < 0.1  # it flew the step
    emulator_err = (tmp_path / "emulator.err").read_text(encoding="utf-8")
    assert "bad frames 0" in emulator_err
    if link == "pty":
        assert "serial line dropped 0 of" in emulator_err


def test_realtime_hover_over_a_pty_at_921600_baud(tmp_path: Path) -> None:
    result = fly_sitl(Config(), 5.0, lockstep=False, workdir=tmp_path, timeout_s=40, link="pty")
    s = result.summary
    print(
        f"\npty real time: state age p50 {s['state_age_p50_ms']} p99 {s['state_age_p99_ms']} ms,"
        f" processing p99 {s['processing_p99_ms']} ms, jitter p99 {s['jitter_p99_ms']} ms"
    )
    assert s["counters"].get("verdict_handover", 0) == 0
    assert s["commanded_ticks"] >= 0.95 * 5.0 / 0.05
    assert s["rx_bad"] == 0
    assert s["state_age_p99_ms"] < 40.0
    emulator_err = (tmp_path / "emulator.err").read_text(encoding="utf-8")
    assert "serial line dropped 0 of" in emulator_err


# ---------------------------------------------------------------------------- reconnection
class Lines:
    """The lines of a process's output pipe, read with ``select`` and a deadline (straight from
    the descriptor: a buffered reader would hide lines it has read ahead from ``select``)."""

    def __init__(self, proc: subprocess.Popen[str], stream: Any) -> None:
        self.proc = proc
        self.fd = stream.fileno()
        self.seen: list[str] = []
        self._pending: list[str] = []
        self._partial = b""

    def wait_for(self, predicate: Callable[[str], bool], timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while True:
            while self._pending:
                line = self._pending.pop(0)
                self.seen.append(line)
                if predicate(line):
                    return line
            left = deadline - time.monotonic()
            if left <= 0:
                tail = "".join(self.seen[-8:])
                raise TimeoutError(f"no such line in {timeout_s:g} s; last lines:\n{tail}")
            ready, _, _ = select.select([self.fd], [], [], left)
            if not ready:
                continue
            data = os.read(self.fd, 65536)
            if not data:
                raise EOFError(f"the process exited {self.proc.poll()}")
            *lines, self._partial = (self._partial + data).split(b"\n")
            self._pending += [ln.decode("utf-8", "replace") + "\n" for ln in lines]


def _log_message(line: str) -> str:
    try:
        return str(json.loads(line).get("msg", ""))
    except json.JSONDecodeError:
        return ""


@contextmanager
def _emulator(link: SitlLink, work: Path, port: int) -> Iterator[tuple[subprocess.Popen[str], str]]:
    listen, extra = emulator_listen(link, work, port)
    argv = [
        sys.executable,
        "-m",
        "sim.cli",
        "serve",
        "--config",
        str(work / "offboard.yaml"),
        "--listen",
        listen,
        *extra,
        "--realtime",
    ]
    env = single_threaded_environment(os.environ)
    with (work / "emulator.err").open("a", encoding="utf-8") as err:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=err, text=True, env=env)
    try:
        line = Lines(proc, proc.stdout).wait_for(lambda _: True, 30.0)
        yield proc, line
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
        if proc.stdout is not None:
            proc.stdout.close()


def _port_of(line: str) -> int:
    words = line.replace(",", " ").split()
    return int(words[words.index("port") + 1])


@pytest.mark.parametrize(("link", "stop"), [("tcp", signal.SIGKILL), ("pty", signal.SIGTERM)])
def test_the_daemon_reconnects_when_the_vehicle_link_comes_back(
    link: SitlLink, stop: signal.Signals, tmp_path: Path
) -> None:
    base = Config()
    config = base.replace(
        daemon=dataclasses.replace(base.daemon, clock="realtime", log_dir=str(tmp_path / "logs")),
        link=dataclasses.replace(base.link, gcs_url="none"),
        mission=dataclasses.replace(base.mission, storage_path=str(tmp_path / "mission.json")),
    )
    write_config(config, tmp_path / "offboard.yaml")
    with _emulator(link, tmp_path, 0) as (first, line):
        emulator_started = time.monotonic()
        port = _port_of(line)
        url = daemon_vehicle_url(link, port, tmp_path)
        argv = [
            sys.executable,
            "-m",
            "offboard.daemon.run",
            "--config",
            str(tmp_path / "offboard.yaml"),
            "--vehicle-url",
            url,
            "--no-arm",
            "--max-wall",
            "40",
            "--log-format",
            "json",
        ]
        env = single_threaded_environment(os.environ)
        daemon = subprocess.Popen(
            argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
        )
        try:
            log = Lines(daemon, daemon.stderr)
            log.wait_for(lambda ln: _log_message(ln) == "vehicle link up", 20.0)
            # The restart shows as time_boot_ms going back by more than 1 s: let the first
            # vehicle's clock (from its summary line) pass 5 s. A wait on a clock, not a sync.
            # (With 2 s, a loaded CI host once reconnected when the new vehicle's clock was
            # within 1 s of the old one's last stamp: its states were in order, no restart.)
            time.sleep(max(0.0, 5.0 - (time.monotonic() - emulator_started)))
            killed = time.monotonic()
            first.send_signal(stop)
            first.wait(10)
            log.wait_for(lambda ln: "link lost" in _log_message(ln), 5.0)
            lost_s = time.monotonic() - killed
            with _emulator(link, tmp_path, port) as (_, again_line):
                restarted = time.monotonic()
                log.wait_for(lambda ln: "link back" in _log_message(ln), 3 * RETRY_S + 1.0)
                back_s = time.monotonic() - restarted
                # the new vehicle's state comes through the new link: its clock starts over
                log.wait_for(lambda ln: "vehicle restarted" in ln, 5.0)
                seen_s = time.monotonic() - restarted
                daemon.send_signal(signal.SIGTERM)
                out, _ = daemon.communicate(timeout=15)
            print(
                f"\n{link}: lost reported {lost_s:.2f} s after the kill, link back "
                f"{back_s:.2f} s and vehicle seen again {seen_s:.2f} s after the new emulator "
                f"printed its URL ({again_line.split(' on ')[1].split(',')[0]})"
            )
            summary = json.loads([ln for ln in out.splitlines() if ln.startswith("{")][-1])
            counters = summary["counters"]
            assert counters["vehicle_link_drops"] == 1
            assert counters["vehicle_link_reconnects"] == 1
            assert counters["vehicle_restarts"] == 1
            lost_lines = [ln for ln in log.seen if "link lost" in _log_message(ln)]
            assert len(lost_lines) == 1  # reported once, not once per retry
            assert back_s < 3 * RETRY_S + 1.0
        finally:
            if daemon.poll() is None:
                daemon.kill()
                daemon.wait(10)
            for stream in (daemon.stdout, daemon.stderr):
                if stream is not None:
                    stream.close()


def test_a_busy_polling_daemon_flies_the_same_lockstep_flight(
    udp_flight: SitlResult, tmp_path: Path
) -> None:
    # daemon.busy_poll_s: the loop polls its links before it sleeps (offboard.io.waiting); the
    # states it answers and the commands it sends are the same, tick for tick.
    base = _step_config()
    config = base.replace(daemon=dataclasses.replace(base.daemon, busy_poll_s=0.05))
    result = fly_sitl(config, FLIGHT_S, workdir=tmp_path, after_s=0.0, timeout_s=60, link="udp")
    s = result.summary
    print(f"\nbusy poll: latency p50 {s['latency_p50_ms']} p99 {s['latency_p99_ms']} ms")
    assert s["commanded_ticks"] == udp_flight.summary["commanded_ticks"]
    assert s["rx_bad"] == 0
    assert _trajectory(result) == _trajectory(udp_flight)
