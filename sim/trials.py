"""``offboard-sim trials``: the vehicle session flown for real, many times, with figures (JSON).

Each trial starts the emulator (real time, on the ground) and ``offboard run`` as separate
processes over UDP loopback and flies them as an operator would, through the daemon's GCS link
(:class:`offboard.operator.link.GroundLink`, the client of ``offboard arm`` and friends):

* ``ground-starts``: arm, take off to ``--altitude`` m, hold ``--hold`` s, land, and wait for
  the disarm; the figures are the peak tilt and climb rate seen in the relayed telemetry,
  the touchdown speed and any crash or failsafe the emulator reported.
* ``arming``: with ``--loss`` of the vehicle link's datagrams dropped both ways, arm and
  disarm ``--tries`` times (retried as an operator would when the daemon answers that the
  vehicle's answer did not come); the figure is the number of command-loss failsafes.

Trials run ``--parallel`` at a time; one JSON object is printed at the end. The emulator's
events are read from the lines it writes on stderr (``offboard-sim: t 12.340 s INFO: armed``).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import functools
import json
import math
import re
import shlex
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml

from offboard.config.schema import SessionConfig
from offboard.core.session.modes import SessionState, session_state_from_mode
from offboard.mavlink.messages.enums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
)
from offboard.operator.link import GroundLink
from offboard.operator.telemetry import Telemetry, tilt_deg
from offboard_tools.sitl import SitlProcesses, sitl_processes

RESEND_S = 1.5
COMMAND_TIMEOUT_S = 8.0
ARM_READY_TIMEOUT_S = 20.0
"""How long a trial retries an arm the daemon says it cannot do yet (no stream), s."""

_TOUCHDOWN = re.compile(r"touchdown (\d+(?:\.\d+)?) m/s")


class TrialError(RuntimeError):
    """A trial could not be carried out (a process, a timeout)."""


def free_udp_port() -> int:
    """A UDP port of 127.0.0.1 that was free a moment ago (for the daemon's GCS link)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@dataclass(frozen=True)
class EmulatorEvents:
    """What the emulator reported on stderr."""

    arms: int
    failsafes: int
    crashes: int
    touchdowns_m_s: tuple[float, ...]

    @staticmethod
    def read(path: Path) -> EmulatorEvents:
        """Parse the emulator's stderr file."""
        text = path.read_text(encoding="utf-8") if path.exists() else ""
        lines = text.splitlines()
        return EmulatorEvents(
            arms=sum(1 for line in lines if line.rstrip().endswith(": armed")),
            failsafes=sum(1 for line in lines if "FAILSAFE" in line),
            crashes=sum(1 for line in lines if "CRASH" in line),
            touchdowns_m_s=tuple(
                float(m.group(1)) for line in lines if (m := _TOUCHDOWN.search(line))
            ),
        )


@dataclass
class FlightWatch:
    """Peaks of the relayed telemetry while a trial flies."""

    peak_tilt_deg: float = 0.0
    max_climb_m_s: float = 0.0
    max_height_m: float = 0.0
    samples: int = 0
    _last_position_s: float = field(default=-1.0, repr=False)

    def update(self, telemetry: Telemetry) -> None:
        """Fold in the latest ATTITUDE and LOCAL_POSITION_NED."""
        if telemetry.attitude is not None:
            self.peak_tilt_deg = max(self.peak_tilt_deg, tilt_deg(telemetry.attitude.value))
        if telemetry.position is not None and telemetry.position.at_s != self._last_position_s:
            p = telemetry.position.value
            self._last_position_s = telemetry.position.at_s
            self.samples += 1
            self.max_climb_m_s = max(self.max_climb_m_s, -p.vz_m_s)
            self.max_height_m = max(self.max_height_m, -p.z_m)


def session_state(telemetry: Telemetry) -> SessionState | None:
    """The daemon's session state from its last HEARTBEAT."""
    beat = telemetry.daemon_heartbeat
    return None if beat is None else session_state_from_mode(beat.value.custom_mode)


def vehicle_armed(telemetry: Telemetry) -> bool | None:
    """The vehicle's armed flag from its relayed HEARTBEAT."""
    beat = telemetry.vehicle_heartbeat
    return None if beat is None else bool(beat.value.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)


def watch_until(
    link: GroundLink, watch: FlightWatch, done: Callable[[Telemetry], bool], timeout_s: float
) -> bool:
    """Poll (recording peaks) until ``done`` or ``timeout_s``; True if it came."""
    until = link.now() + timeout_s
    while not done(link.telemetry):
        if link.now() >= until:
            return False
        link.poll(min(until, link.now() + 0.1))
        watch.update(link.telemetry)
    return True


def command(link: GroundLink, cmd: int, params: Sequence[float] = ()) -> int | None:
    """One operator command through the daemon; its result (None: no answer)."""
    outcome = link.command(cmd, params, resend_s=RESEND_S, timeout_s=COMMAND_TIMEOUT_S)
    return outcome.result


def retried(
    link: GroundLink, cmd: int, params: Sequence[float] = (), timeout_s: float = 20.0
) -> int | None:
    """A command an operator retries while the daemon says 'not yet' (its idle stream has not
    run long) or 'failed' (the vehicle's answer was lost on a lossy link); its last result."""
    until = link.now() + timeout_s
    while True:
        result = command(link, cmd, params)
        retry = result in (MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_FAILED)
        if not retry or link.now() >= until:
            return result
        link.listen(link.now() + 0.3)


def arm_when_ready(link: GroundLink) -> int | None:
    """Arm, retried as :func:`retried` does."""
    return retried(link, MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), ARM_READY_TIMEOUT_S)


@dataclass(frozen=True)
class GroundStartFigures:
    """One ground start (figures from the relayed telemetry and the emulator's events)."""

    armed: bool
    reached_hold: bool
    landed: bool
    disarmed: bool
    crashes: int
    failsafes: int
    peak_tilt_deg: float
    max_climb_m_s: float
    max_height_m: float
    touchdown_m_s: float | None
    wall_s: float
    error: str = ""


def write_flight_config(path: Path, log_dir: Path, extra: dict[str, Any] | None = None) -> Path:
    """A daemon config for trials: real time, missions kept in the work directory, no fixed
    GCS target (trials talk to the daemon through their own ground link, and must not reach
    a real QGroundControl on 127.0.0.1:14550)."""
    sections: dict[str, Any] = {
        "daemon": {"clock": "realtime", "log_dir": str(log_dir)},
        "mission": {"storage_path": str(path.parent / "mission.json")},
        "link": {"gcs_targets": []},
    }
    for key, value in (extra or {}).items():
        sections.setdefault(key, {}).update(value)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(sections), encoding="utf-8")
    return path


@contextlib.contextmanager
def on_the_ground(
    workdir: Path, emulator_args: Sequence[str] = (), python: str = sys.executable
) -> Iterator[tuple[SitlProcesses, GroundLink]]:
    """An emulator on the ground (real time) and a daemon that does not arm by itself, both
    processes, with a :class:`GroundLink` on the daemon's GCS link (announced); stopped on
    leaving the block (the daemon first: its stop action)."""
    workdir.mkdir(parents=True, exist_ok=True)
    config = write_flight_config(workdir / "offboard.yaml", workdir / "logs")
    gcs_port = free_udp_port()
    with (
        sitl_processes(
            config,
            workdir,
            duration_s=1e5,
            max_wall_s=600.0,
            lockstep=False,
            emulator_args=("--initial", "ground", *emulator_args),
            daemon_args=("--no-arm", "--gcs-url", f"udpin:127.0.0.1:{gcs_port}"),
            capture_daemon_stdout=False,
            python=python,
        ) as sitl,
        GroundLink(f"udpout:127.0.0.1:{gcs_port}") as link,
    ):
        link.heartbeat()
        yield sitl, link


def ground_start(
    workdir: Path,
    altitude_m: float = 10.0,
    hold_s: float = 10.0,
    emulator_args: Sequence[str] = (),
    python: str = sys.executable,
) -> GroundStartFigures:
    """Arm, take off, hold, land, disarm: one trial in ``workdir`` (``emulator_args``: extra
    ``offboard-sim serve`` options, e.g. wind, noise, a seed)."""
    started = time.monotonic()
    watch = FlightWatch()
    steps = {"armed": False, "hold": False, "landed": False, "disarmed": False}
    error = ""
    with on_the_ground(workdir, emulator_args, python) as (sitl, link):
        try:
            if not link.settle(link.now() + 20.0):
                raise TrialError("the daemon was not heard")
            steps["armed"] = arm_when_ready(link) == MAV_RESULT_ACCEPTED
            if not steps["armed"]:
                raise TrialError("arm not accepted")
            takeoff = command(link, MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, altitude_m))
            if takeoff != MAV_RESULT_ACCEPTED:
                raise TrialError(f"takeoff answered {takeoff}")
            steps["hold"] = watch_until(
                link, watch, lambda t: session_state(t) is SessionState.HOLD, 60.0
            )
            watch_until(link, watch, lambda t: False, hold_s)
            if command(link, MAV_CMD_NAV_LAND) != MAV_RESULT_ACCEPTED:
                raise TrialError("land not accepted")
            steps["landed"] = watch_until(
                link, watch, lambda t: session_state(t) is SessionState.LANDED, 90.0
            )
            steps["disarmed"] = watch_until(
                link,
                watch,
                lambda t: session_state(t) is SessionState.STANDBY and vehicle_armed(t) is False,
                15.0,
            )
        except TrialError as err:
            error = str(err)
        emulator_err = sitl.emulator_err
    events = EmulatorEvents.read(emulator_err)
    return GroundStartFigures(
        armed=steps["armed"],
        reached_hold=steps["hold"],
        landed=steps["landed"],
        disarmed=steps["disarmed"],
        crashes=events.crashes,
        failsafes=events.failsafes,
        peak_tilt_deg=watch.peak_tilt_deg,
        max_climb_m_s=watch.max_climb_m_s,
        max_height_m=watch.max_height_m,
        touchdown_m_s=max(events.touchdowns_m_s) if events.touchdowns_m_s else None,
        wall_s=time.monotonic() - started,
        error=error,
    )


@dataclass(frozen=True)
class ArmingFigures:
    """Arm / disarm cycles over a lossy vehicle link."""

    loss: float
    tries: int
    arms_accepted: int
    disarms_accepted: int
    failsafes: int
    vehicle_arms: int
    wall_s: float
    error: str = ""


def arming(
    workdir: Path, loss: float, tries: int = 20, python: str = sys.executable
) -> ArmingFigures:
    """``tries`` arm / disarm cycles on the ground with ``loss`` of the vehicle link dropped
    both ways; counts the emulator's command-loss failsafes."""
    started = time.monotonic()
    arms = disarms = 0
    error = ""
    loss_args = ("--link-loss", str(loss), "--uplink-loss", str(loss))
    with on_the_ground(workdir, loss_args, python) as (sitl, link):
        try:
            if not link.settle(link.now() + 20.0):
                raise TrialError("the daemon was not heard")
            for _ in range(tries):
                if arm_when_ready(link) != MAV_RESULT_ACCEPTED:
                    continue
                arms += 1
                link.listen(link.now() + 1.0)  # armed on the ground: idle commands stream
                result = retried(link, MAV_CMD_COMPONENT_ARM_DISARM, (0.0,))
                disarms += result == MAV_RESULT_ACCEPTED
                watch_until(link, FlightWatch(), lambda t: vehicle_armed(t) is False, 5.0)
        except TrialError as err:
            error = str(err)
        emulator_err = sitl.emulator_err
    events = EmulatorEvents.read(emulator_err)
    return ArmingFigures(
        loss=loss,
        tries=tries,
        arms_accepted=arms,
        disarms_accepted=disarms,
        failsafes=events.failsafes,
        vehicle_arms=events.arms,
        wall_s=time.monotonic() - started,
        error=error,
    )


T = TypeVar("T")


def run_parallel(jobs: Sequence[Callable[[], T]], parallel: int) -> list[T]:
    """Each job in a thread (each drives its own processes), ``parallel`` at a time."""
    with concurrent.futures.ThreadPoolExecutor(max_workers=parallel) as pool:
        return list(pool.map(lambda job: job(), jobs))


def ground_starts_report(
    results: Sequence[GroundStartFigures], climb_limit_m_s: float
) -> dict[str, Any]:
    """The figures of many ground starts, and every trial's."""
    ok = [r for r in results if r.landed and r.disarmed and not r.crashes]
    touchdowns = [r.touchdown_m_s for r in results if r.touchdown_m_s is not None]
    return {
        "trials": len(results),
        "landed_and_disarmed": len(ok),
        "crashes": sum(r.crashes for r in results),
        "failsafes": sum(r.failsafes for r in results),
        "peak_tilt_deg": max((r.peak_tilt_deg for r in results), default=math.nan),
        "max_climb_m_s": max((r.max_climb_m_s for r in results), default=math.nan),
        "climb_limit_m_s": climb_limit_m_s,
        "max_touchdown_m_s": max(touchdowns, default=math.nan),
        "errors": [r.error for r in results if r.error],
        "each": [asdict(r) for r in results],
    }


def command_line(args: argparse.Namespace) -> int:
    """Run the trials asked for and print their figures."""
    climb_limit = SessionConfig().climb_speed_m_s
    base = Path(args.workdir) if args.workdir else Path(tempfile.mkdtemp(prefix="offboard-trials-"))
    report: dict[str, Any]
    if args.kind == "ground-starts":
        extra = shlex.split(args.emulator_args)
        starts = [
            functools.partial(
                ground_start,
                base / f"start-{i:02d}",
                args.altitude,
                args.hold,
                [*extra, "--seed", str(i)] if extra else [],
            )
            for i in range(args.count)
        ]
        report = ground_starts_report(run_parallel(starts, args.parallel), climb_limit)
    else:
        cycles = [
            functools.partial(arming, base / f"arming-{loss:g}", loss, args.tries)
            for loss in args.loss
        ]
        report = {"arming": [asdict(r) for r in run_parallel(cycles, args.parallel)]}
    report["workdir"] = str(base)
    print(json.dumps(report, indent=1))
    return 0


def register(subparsers: Any) -> None:
    """Add ``trials`` to ``offboard-sim``."""
    p = subparsers.add_parser(
        "trials", help="fly the vehicle session for real, many times (JSON figures)"
    )
    p.add_argument(
        "kind",
        choices=("ground-starts", "arming"),
        help=(
            "ground-starts: emulator + daemon processes take off, hold and land; arming:"
            " arm/disarm cycles over a lossy link"
        ),
    )
    p.add_argument("--count", type=int, default=20, help="ground starts to fly")
    p.add_argument("--altitude", type=float, default=10.0, help="takeoff height, m")
    p.add_argument("--hold", type=float, default=10.0, help="hold time at the top, s")
    p.add_argument(
        "--loss", type=float, nargs="+", default=[0.05, 0.2], help="arming: datagram loss"
    )
    p.add_argument("--tries", type=int, default=20, help="arming: arm/disarm cycles per loss")
    p.add_argument("--parallel", type=int, default=2, help="trials at a time")
    p.add_argument(
        "--emulator-args",
        default="",
        metavar="ARGS",
        help="ground starts: extra offboard-sim serve options, e.g. '--wind 3,0,0 --noise' "
        "(each trial gets its own --seed)",
    )
    p.add_argument("--workdir", help="keep the trials' logs here (default: a temporary dir)")
    p.set_defaults(func=command_line)


__all__ = [
    "ArmingFigures",
    "EmulatorEvents",
    "GroundStartFigures",
    "TrialError",
    "arming",
    "ground_start",
    "on_the_ground",
    "register",
]
