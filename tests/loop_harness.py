"""Start the emulator and the daemon as separate processes and watch them (tests only).

Waiting is event-driven: a reader thread per pipe turns lines into a queue, and the tests
block on that queue with a deadline; nothing sleeps blindly.
"""

from __future__ import annotations

import csv
import itertools
import json
import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

import yaml

from offboard.io import flightlog

PYTHON = sys.executable


class LineStream:
    """Lines of a pipe, read by a thread into a queue (the pipe never fills up)."""

    def __init__(self, pipe: IO[str]) -> None:
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.seen: list[str] = []
        self._thread = threading.Thread(target=self._pump, args=(pipe,), daemon=True)
        self._thread.start()

    def _pump(self, pipe: IO[str]) -> None:
        for line in pipe:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def wait_for(self, predicate: Callable[[str], bool], timeout_s: float) -> str:
        """The first new line for which ``predicate`` holds; raises TimeoutError."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("no matching line; last lines:\n" + "\n".join(self.seen[-15:]))
            try:
                line = self.lines.get(timeout=remaining)
            except queue.Empty:
                continue
            if line is None:
                raise TimeoutError("stream closed; last lines:\n" + "\n".join(self.seen[-15:]))
            self.seen.append(line)
            if predicate(line):
                return line


def json_event(line: str) -> dict[str, Any] | None:
    """A JSON log line as a dict (None for anything else)."""
    try:
        data = json.loads(line)
    except json.JSONDecodeError:
        return None
    return data if isinstance(data, dict) else None


def is_transition(to: str, kind: str = "verdict") -> Callable[[str], bool]:
    """Predicate: a daemon log line reporting a ``kind`` transition to ``to``."""

    def check(line: str) -> bool:
        ev = json_event(line) or {}
        return ev.get("msg") == "transition" and ev.get("kind") == kind and ev.get("to") == to

    return check


class Proc:
    """A child process with its stdout / stderr as :class:`LineStream`."""

    def __init__(self, argv: Sequence[str], env: dict[str, str] | None = None) -> None:
        self.argv = list(argv)
        self.popen = subprocess.Popen(
            self.argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        assert self.popen.stdout is not None
        assert self.popen.stderr is not None
        self.stdout = LineStream(self.popen.stdout)
        self.stderr = LineStream(self.popen.stderr)

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM, then wait; SIGKILL if it does not stop in time."""
        if self.popen.poll() is None:
            self.popen.terminate()
        try:
            return self.popen.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            return self.popen.wait(timeout_s)

    def kill(self) -> None:
        """SIGKILL and reap."""
        self.popen.kill()
        self.popen.wait(10.0)

    def wait(self, timeout_s: float) -> int:
        """Wait for the exit code."""
        return self.popen.wait(timeout_s)


def start_emulator(
    port: int = 0, lockstep: bool = True, extra: Sequence[str] = (), timeout_s: float = 20.0
) -> tuple[Proc, int]:
    """``offboard-sim serve`` on 127.0.0.1:port (0: ephemeral); returns it and its port."""
    clock = "--lockstep" if lockstep else "--realtime"
    argv = [PYTHON, "-m", "sim.cli", "serve", "--listen", f"udpin:127.0.0.1:{port}", clock]
    proc = Proc([*argv, *extra])
    line = proc.stdout.wait_for(lambda s: bool(s.strip()), timeout_s)
    if port:
        return proc, port
    return proc, parse_port(line)


def parse_port(summary: str) -> int:
    """The port out of the emulator's one-line summary (``... port PORT, ...``)."""
    tokens = summary.replace(",", " ").split()
    for word, value in itertools.pairwise(tokens):
        if word == "port" and value.isdigit():
            return int(value)
    raise ValueError(f"no port in emulator summary {summary!r}")


def write_config(path: Path, sections: dict[str, Any]) -> Path:
    """A YAML config file with the given sections.

    Unless ``sections`` names ``link.gcs_targets``, the daemon's GCS link sends to no fixed
    target: test daemons do not all talk to a real QGroundControl on 127.0.0.1:14550.
    """
    link = {"gcs_targets": [], **sections.get("link", {})}
    path.write_text(yaml.safe_dump({**sections, "link": link}), encoding="utf-8")
    return path


def start_daemon(
    config: Path,
    port: int,
    log_dir: Path,
    extra: Sequence[str] = (),
    env: dict[str, str] | None = None,
) -> Proc:
    """``offboard run`` against the emulator on ``port`` (armed on start unless ``extra``
    says ``--no-arm``)."""
    arm = [] if "--no-arm" in extra else ["--arm"]
    argv = [
        PYTHON,
        "-m",
        "offboard.daemon.run",
        "--config",
        str(config),
        "--vehicle-url",
        f"udpout:127.0.0.1:{port}",
        "--log-dir",
        str(log_dir),
        *arm,
        *extra,
    ]
    full_env = dict(os.environ)
    full_env.pop("NOTIFY_SOCKET", None)
    full_env.update(env or {})
    return Proc(argv, env=full_env)


def read_flight_log(log_dir: Path) -> list[dict[str, str]]:
    """The rows of the (single) CSV flight log in ``log_dir`` (NED/FRD columns)."""
    paths = sorted(log_dir.glob("flight-*.csv"))
    assert paths, f"no flight log in {log_dir}"
    return flightlog.read_flight_log(paths[-1], allow_empty=True)


def wait_for_commanded_ticks(log_dir: Path, ticks: int, timeout_s: float) -> None:
    """Block until the daemon's flight log holds ``ticks`` commanded rows (it is flushed per
    tick), checking every 20 ms; fail after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        paths = sorted(log_dir.glob("flight-*.csv"))
        if paths:
            with paths[-1].open(encoding="utf-8") as f:
                if sum(r["verdict"] == "command" for r in csv.DictReader(f)) >= ticks:
                    return
        time.sleep(0.02)
    raise AssertionError(f"fewer than {ticks} commanded ticks in {log_dir} after {timeout_s} s")


def summary_of(proc: Proc, timeout_s: float) -> dict[str, Any]:
    """The daemon's JSON summary line (its last stdout line)."""
    line = proc.stdout.wait_for(lambda s: s.startswith("{") and '"ticks"' in s, timeout_s)
    data: dict[str, Any] = json.loads(line)
    return data
