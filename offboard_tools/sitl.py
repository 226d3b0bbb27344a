"""Software in the loop: start ``offboard-sim`` and ``offboard run`` as processes, fly, measure.

:func:`fly_sitl` is what ``offboard demo`` and ``offboard bench loop`` build on: it starts the
emulator on an ephemeral UDP port, points a daemon at it (lockstep or real time), lets the
daemon fly ``duration_s`` of flight time and exit, stops the emulator and returns the
daemon's run summary and the figures of its flight log (tracking RMS, tilt, ladder rungs).
Both processes log into ``workdir``. Everything is bounded by ``timeout_s``.

:func:`sitl_processes` is the one way the pair is started (``fly_sitl`` and the experiments'
``--mavlink`` backend use it): a context manager that starts the emulator, reads its port
from the summary line it prints, starts the daemon against it, and stops both on exit.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import math
import os
import select
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from offboard.config import Config
from offboard.config.schema import SigningConfig
from offboard.core.model import X, Y, Z
from offboard.errors import OffboardError
from offboard.io.flightlog import model_reference, model_state, read_flight_log
from offboard.threads import single_threaded_environment

SitlLink = Literal["udp", "tcp", "pty"]
"""How the daemon reaches the emulator: UDP (``udpin:`` / ``udpout:``), TCP (``tcpin:`` /
``tcp:``) or a pty pair (``pty:`` / ``serial:PATH:BAUD``, the slave behind a symlink)."""
PTY_BAUD = 921600
"""The pty link's baud rate (the emulator paces its sends at it)."""
LINKS: dict[str, SitlLink] = {"udp": "udp", "tcp": "tcp", "pty": "pty"}
"""The links by name (for command-line choices)."""
SitlAutopilot = Literal["generic", "px4", "ardupilot"]
"""Which autopilot ``offboard-sim`` plays (``--autopilot``)."""
AUTOPILOT_ARGS: dict[str, tuple[str, ...]] = {
    "generic": (),
    "px4": ("--autopilot", "px4"),
    # ArduPilot's own defaults (GUID_OPTIONS 0, ATC_ANGLE_BOOST 1) are refused by the daemon:
    # set what the README's "Flying a real vehicle" asks for.
    "ardupilot": (
        "--autopilot", "ardupilot", "--param", "GUID_OPTIONS=8", "--param", "ATC_ANGLE_BOOST=0",
    ),
}  # fmt: skip
"""``offboard-sim serve`` options that make it each autopilot, set up to be flown."""


class SitlError(OffboardError):
    """The emulator or the daemon did not start, or did not finish in time."""


def config_to_mapping(config: Any) -> Any:
    """A config dataclass as plain YAML-able data (tuples become lists)."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return {
            f.name: config_to_mapping(getattr(config, f.name)) for f in dataclasses.fields(config)
        }
    if isinstance(config, tuple | list):
        return [config_to_mapping(v) for v in config]
    return config


@dataclass(frozen=True)
class SitlResult:
    """The outcome of one SITL flight.

    Attributes:
        summary: the daemon's run summary (latency in ms, RTF, counters ...).
        metrics: figures of the flight log: ``tracking_rms_m`` (after ``after_s``),
            ``max_tilt_deg``, ``ticks_<rung>`` counts, ``final_position_m``.
        flight_log: path of the daemon's CSV.
        workdir: where both processes logged.
    """

    summary: dict[str, Any]
    metrics: dict[str, Any]
    flight_log: Path
    workdir: Path


def _read_line(proc: subprocess.Popen[str], timeout_s: float) -> str:
    """The first stdout line of ``proc`` within ``timeout_s`` (select, no busy wait)."""
    stream = proc.stdout
    if stream is None:
        raise SitlError("no stdout pipe")
    ready, _, _ = select.select([stream], [], [], timeout_s)
    if not ready:
        raise SitlError(f"{proc.args!r} printed nothing in {timeout_s:g} s")
    return stream.readline()


def _port_of(summary_line: str) -> int:
    tokens = summary_line.replace(",", " ").split()
    for word, value in itertools.pairwise(tokens):
        if word == "port" and value.isdigit():
            return int(value)
    raise SitlError(f"no port in the emulator summary {summary_line!r}")


def flight_metrics(log_path: Path, after_s: float) -> dict[str, Any]:
    """Figures of a daemon CSV flight log (commanded ticks only).

    ``final_position_m`` is the last commanded state's position in the model frame
    (x north, y west, z up, m), as ``offboard demo --in-process`` reports it; the log's own
    columns are NED.

    Raises:
        FlightLogError: the file is not a flight log.
    """
    rows = [
        r
        for r in read_flight_log(log_path, allow_empty=True)
        if r["verdict"] == "command" and r["rung"] != "none"
    ]
    if not rows:
        return {"ticks": 0}
    sq = [
        float(np.sum((model_state(r)[[X, Y, Z]] - model_reference(r)[0:3]) ** 2))
        for r in rows
        if float(r["t_s"]) >= after_s
    ]
    tilt_deg = max(max(abs(float(r["roll_deg"])), abs(float(r["pitch_deg"]))) for r in rows)
    rungs = [r["rung"] for r in rows]
    last = model_state(rows[-1])
    return {
        "ticks": len(rows),
        "tracking_after_s": after_s,
        "tracking_rms_m": math.sqrt(sum(sq) / len(sq)) if sq else math.nan,
        "max_tilt_deg": tilt_deg,
        **{f"ticks_{s}": rungs.count(s) for s in sorted(set(rungs))},
        "final_position_m": [float(last[X]), float(last[Y]), float(last[Z])],
    }


def write_config(config: object, path: Path) -> Path:
    """Write a config dataclass as a YAML file; returns ``path``.

    A SITL setup writes two: the flight :class:`~offboard.config.Config` (both processes
    read it) and the emulator's ``sim.config.EmulatorConfig`` (``--emulator-config``).
    """
    path.write_text(yaml.safe_dump(config_to_mapping(config)), encoding="utf-8")
    return path


def _tail(path: Path, chars: int = 800) -> str:
    """The last ``chars`` characters of a process's stderr file ('' if there is none)."""
    try:
        return path.read_text(encoding="utf-8", errors="replace")[-chars:]
    except OSError:
        return ""


def _stop(proc: subprocess.Popen[str]) -> None:
    """Terminate ``proc`` if it still runs (SIGTERM, then SIGKILL after 10 s)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10.0)


@dataclass(frozen=True)
class SitlProcesses:
    """A running emulator / daemon pair (see :func:`sitl_processes`).

    Attributes:
        port: the emulator's UDP or TCP port on 127.0.0.1, read from its stdout summary line
            (0 on a pty).
        emulator: the ``offboard-sim serve`` process.
        daemon: the ``offboard run`` process (stdout piped if asked for, else discarded).
        workdir: where ``emulator.err`` and ``daemon.err`` are written.
    """

    port: int
    emulator: subprocess.Popen[str]
    daemon: subprocess.Popen[str]
    workdir: Path
    vehicle_url: str = ""
    """The daemon's ``--vehicle-url``."""

    @property
    def daemon_err(self) -> Path:
        """The daemon's stderr file."""
        return self.workdir / "daemon.err"

    @property
    def emulator_err(self) -> Path:
        """The emulator's stderr file."""
        return self.workdir / "emulator.err"


@contextlib.contextmanager
def sitl_processes(
    config_path: Path,
    workdir: Path,
    duration_s: float,
    max_wall_s: float,
    lockstep: bool = True,
    emulator_config_path: Path | None = None,
    emulator_args: Sequence[str] = (),
    daemon_args: Sequence[str] = (),
    capture_daemon_stdout: bool = True,
    start_timeout_s: float = 30.0,
    python: str = sys.executable,
    link: SitlLink = "udp",
) -> Iterator[SitlProcesses]:
    """Start the emulator, then a daemon flying against it; stop both on leaving the block.

    The emulator listens on an ephemeral UDP port of 127.0.0.1; its port is read from the
    summary line it prints on stdout (select, no polling). The daemon is started with
    ``--vehicle-url udpout:127.0.0.1:PORT``. Waiting for the daemon is the caller's business;
    on exit whatever still runs is terminated (daemon first).

    Args:
        config_path: the flight YAML config both processes read (see :func:`write_config`).
        workdir: where the processes' stderr files go.
        duration_s: the daemon's ``--duration``, flight time, s.
        max_wall_s: the daemon's ``--max-wall``, wall time from its start, s.
        lockstep: ``--lockstep`` (else ``--realtime``) for the emulator.
        emulator_config_path: the emulator's own YAML config (``--emulator-config``; None:
            its built-in defaults); the flight config has no emulator section.
        emulator_args: extra ``offboard-sim serve`` options (``--log``, gusts ...).
        daemon_args: extra ``offboard run`` options (``--log-level`` ...).
        capture_daemon_stdout: pipe the daemon's stdout (its JSON run summary) for the caller.
        start_timeout_s: how long the emulator may take to print its port, s (wall).
        python: interpreter of both processes.
        link: ``udp`` (the default), ``tcp`` (the emulator a TCP server on an ephemeral
            port) or ``pty`` (a pty pair at :data:`PTY_BAUD`, its slave linked at
            ``workdir/vehicle.pty``, the daemon on ``serial:workdir/vehicle.pty:BAUD``).

    Raises:
        SitlError: the emulator did not report its port in time.
    """
    listen, pty_args = emulator_listen(link, workdir)
    emu_argv = [
        python,
        "-m",
        "sim.cli",
        "serve",
        "--config",
        str(config_path),
        "--listen",
        listen,
        *pty_args,
        "--lockstep" if lockstep else "--realtime",
        *(["--emulator-config", str(emulator_config_path)] if emulator_config_path else []),
        *emulator_args,
    ]
    daemon_out = subprocess.PIPE if capture_daemon_stdout else subprocess.DEVNULL
    with (
        (workdir / "emulator.err").open("w", encoding="utf-8") as emu_err,
        (workdir / "daemon.err").open("w", encoding="utf-8") as d_err,
    ):
        env = single_threaded_environment(os.environ)
        emulator = subprocess.Popen(
            emu_argv, stdout=subprocess.PIPE, stderr=emu_err, text=True, env=env
        )
        daemon: subprocess.Popen[str] | None = None
        try:
            line = _read_line(emulator, start_timeout_s)
            if not line:
                emulator.wait(10.0)
                raise SitlError(
                    f"the emulator exited {emulator.returncode}: {_tail(workdir / 'emulator.err')}"
                )
            port = _port_of(line)
            vehicle_url = daemon_vehicle_url(link, port, workdir)
            daemon_argv = [
                python,
                "-m",
                "offboard.daemon.run",
                "--config",
                str(config_path),
                "--vehicle-url",
                vehicle_url,
                "--duration",
                str(duration_s),
                "--max-wall",
                str(max_wall_s),
                *([] if "--no-arm" in daemon_args else ["--arm"]),  # SITL: arm on start
                *daemon_args,
            ]
            daemon = subprocess.Popen(
                daemon_argv, stdout=daemon_out, stderr=d_err, text=True, env=env
            )
            yield SitlProcesses(port, emulator, daemon, workdir, vehicle_url)
        finally:
            for proc in (daemon, emulator):
                if proc is not None:
                    _stop(proc)
            for stream in (emulator.stdout, daemon.stdout if daemon is not None else None):
                if stream is not None:
                    stream.close()


def emulator_listen(link: SitlLink, workdir: Path, port: int = 0) -> tuple[str, list[str]]:
    """The emulator's ``--listen`` URL (and extra options) for ``link`` on 127.0.0.1."""
    if link == "tcp":
        return f"tcpin:127.0.0.1:{port}", []
    if link == "pty":
        return f"pty:{PTY_BAUD}", ["--pty-link", str(workdir / "vehicle.pty")]
    return f"udpin:127.0.0.1:{port}", []


def daemon_vehicle_url(link: SitlLink, port: int, workdir: Path) -> str:
    """The daemon's ``--vehicle-url`` for an emulator started with :func:`emulator_listen`."""
    if link == "tcp":
        return f"tcp:127.0.0.1:{port}"
    if link == "pty":
        return f"serial:{workdir / 'vehicle.pty'}:{PTY_BAUD}"
    return f"udpout:127.0.0.1:{port}"


WORKDIR_PREFIX = "offboard-sitl-"
"""Name prefix of the temporary directories of a flight without a ``workdir``."""


@contextlib.contextmanager
def temporary_workdir(keep: bool = False) -> Iterator[Path]:
    """A new ``offboard-sitl-*`` directory in the system's temporary directory for the
    block's flights: removed when the block ends, unless ``keep``, and kept when it ends
    with an error (the logs there explain it; the error names them)."""
    work = Path(tempfile.mkdtemp(prefix=WORKDIR_PREFIX))
    yield work
    if not keep:
        shutil.rmtree(work, ignore_errors=True)


def fly_sitl(
    config: Config,
    duration_s: float,
    lockstep: bool = True,
    emulator_args: Sequence[str] = (),
    workdir: Path | None = None,
    emulator_config_path: Path | None = None,
    after_s: float = 10.0,
    timeout_s: float = 120.0,
    link: SitlLink = "udp",
    signing_key: Path | None = None,
) -> SitlResult:
    """Fly ``config`` (its reference) for ``duration_s`` of flight time over loopback UDP (or
    TCP, or a pty pair: ``link``, see :func:`sitl_processes`).

    Args:
        config: the daemon's configuration (``daemon.clock`` and the URLs are overridden).
        duration_s: flight time to fly, s.
        lockstep: lockstep (deterministic, fast) or real time.
        emulator_args: extra ``offboard-sim serve`` options (gusts, motor limits ...).
        workdir: where logs go (default: a new temporary directory, left for the caller;
            :func:`temporary_workdir` removes its own).
        emulator_config_path: the emulator's YAML config (None: its built-in defaults).
        after_s: tracking RMS is taken over flight times from this on, s.
        timeout_s: wall-clock bound on the whole run, s.
        link: ``udp``, ``tcp`` or ``pty`` (see :func:`sitl_processes`).
        signing_key: sign the vehicle link with the key in this file (mode 0600): the
            emulator's ``--signing-key`` and the daemon's ``link.vehicle_signing`` (its
            timestamps in ``workdir``); None: unsigned.

    Raises:
        SitlError: a process failed to start or to finish in time.
    """
    work = workdir or Path(tempfile.mkdtemp(prefix=WORKDIR_PREFIX))
    work.mkdir(parents=True, exist_ok=True)
    clock: Literal["lockstep", "realtime"] = "lockstep" if lockstep else "realtime"
    link_cfg = dataclasses.replace(config.link, gcs_url="none")
    if signing_key is not None:
        emulator_args = [*emulator_args, "--signing-key", str(signing_key)]
        link_cfg = dataclasses.replace(link_cfg, vehicle_signing=SigningConfig(str(signing_key)))
    cfg = config.replace(
        daemon=dataclasses.replace(config.daemon, clock=clock, log_dir=str(work / "logs")),
        link=link_cfg,
        mission=dataclasses.replace(config.mission, storage_path=str(work / "mission.json")),
    )
    config_path = write_config(cfg, work / "offboard.yaml")
    deadline = time.monotonic() + timeout_s
    with sitl_processes(
        config_path,
        work,
        duration_s,
        max_wall_s=timeout_s,
        lockstep=lockstep,
        emulator_config_path=emulator_config_path,
        emulator_args=emulator_args,
        start_timeout_s=min(30.0, timeout_s),
        link=link,
    ) as sitl:
        try:
            out, _ = sitl.daemon.communicate(timeout=max(1.0, deadline - time.monotonic() + 5.0))
        except subprocess.TimeoutExpired as err:
            raise SitlError(f"the daemon did not finish in {timeout_s:g} s") from err
        if sitl.daemon.returncode != 0:
            raise SitlError(f"the daemon exited {sitl.daemon.returncode}; see {sitl.daemon_err}")
    lines = [line for line in out.splitlines() if line.startswith("{")]
    if not lines:
        raise SitlError("the daemon printed no summary")
    summary: dict[str, Any] = json.loads(lines[-1])
    log_path = Path(summary["log_path"])
    return SitlResult(summary, flight_metrics(log_path, after_s), log_path, work)


__all__ = [
    "PTY_BAUD",
    "WORKDIR_PREFIX",
    "SitlError",
    "SitlLink",
    "SitlProcesses",
    "SitlResult",
    "config_to_mapping",
    "daemon_vehicle_url",
    "emulator_listen",
    "flight_metrics",
    "fly_sitl",
    "sitl_processes",
    "temporary_workdir",
    "write_config",
]
