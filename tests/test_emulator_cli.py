"""``offboard-sim`` as a real subprocess: summary line, port file, lockstep speed, log, signals."""

from __future__ import annotations

import csv
import json
import select
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from offboard.config import VehicleConfig
from offboard.core.model import VehicleParams
from offboard.errors import ConfigError
from sim.cli import build_parser, main
from sim.serve import emulator_config
from tests.emulator_client import Client, Lockstep, mavlink

HOVER = VehicleParams.from_config(VehicleConfig()).hover_speed_rad_s
START_TIMEOUT_S = 20.0


def _command() -> list[str]:
    script = shutil.which("offboard-sim", path=str(Path(sys.executable).parent))
    return [script] if script else [sys.executable, "-m", "sim.cli"]


@contextmanager
def offboard_sim(tmp_path: Path, *args: str) -> Iterator[tuple[subprocess.Popen[str], int, str]]:
    """Start ``offboard-sim`` on an ephemeral port; yields (process, port, summary line)."""
    port_file = tmp_path / "port"
    proc = subprocess.Popen(
        [*_command(), *args, "--listen", "udpin:127.0.0.1:0", "--port-file", str(port_file)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        readable, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT_S)
        assert readable, "offboard-sim printed no summary"
        summary = proc.stdout.readline().strip()
        port = int(port_file.read_text(encoding="utf-8"))
        yield proc, port, summary
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)


def _stop(proc: subprocess.Popen[str], signum: int) -> int:
    proc.send_signal(signum)
    return proc.wait(timeout=5.0)


def test_lockstep_subprocess_is_not_paced_by_the_wall_clock_and_logs(tmp_path: Path) -> None:
    log = tmp_path / "flight.csv"
    with offboard_sim(tmp_path, "--lockstep", "--log", str(log)) as (proc, port, summary):
        assert f"port {port}" in summary
        assert "lockstep" in summary
        assert "sysid 1 compid 1" in summary
        client = Client(port)
        client.connect()
        loop = Lockstep(client)
        loop.idle()
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
        first, _ = loop.step([HOVER] * 4)
        start = time.perf_counter()
        steps = 200
        for _ in range(steps):
            attitude, position = loop.step([HOVER] * 4)
        wall_s = time.perf_counter() - start
        sim_s = (attitude.time_boot_ms - first.time_boot_ms) / 1000.0
        assert sim_s == pytest.approx(steps * 0.05)
        speedup = sim_s / wall_s
        print(f"lockstep speed-up over real time: {speedup:.1f}x")
        # Not paced by the wall clock (real time would be 1x). The figure itself is the host's
        # speed: 20-40x on a fast host, 11-15x on a slow or loaded one (`offboard-sim bench`
        # prints it); a bound at its level failed whenever the host ran slow.
        assert speedup >= 5.0
        assert position.z == pytest.approx(-10.0, abs=1e-2)
        client.close()
        assert _stop(proc, signal.SIGTERM) == 0
    with log.open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= steps * 5  # 10 ms physics steps
    armed = [r for r in rows if r["armed"] == "1"]
    assert armed
    assert float(armed[-1]["z_m"]) == pytest.approx(10.0, abs=1e-2)
    assert float(armed[-1]["cmd3_rad_s"]) == pytest.approx(HOVER, rel=1e-6)


def test_realtime_subprocess_serves_and_stops_on_sigint(tmp_path: Path) -> None:
    args = ("--realtime", "--motor-max-rpm", "4500,4500,2700,4500", "--wind", "3,0,0")
    with offboard_sim(tmp_path, *args) as (proc, port, summary):
        assert "real time" in summary
        client = Client(port)
        hb = client.connect()
        assert hb.type == mavlink.MAV_TYPE_QUADROTOR
        attitude = client.recv("ATTITUDE")
        assert attitude.get_srcComponent() == 1
        client.close()
        assert _stop(proc, signal.SIGINT) == 0


def test_motor_failure_at_hover_falls_crashes_and_is_logged_on_stderr(tmp_path: Path) -> None:
    args = ("--lockstep", "--motor-failure", "3@1.0", "--arm-stream-s", "0.4")
    with offboard_sim(tmp_path, *args) as (proc, port, summary):
        assert "motor 3 fails at 1 s" in summary
        assert "arm stream 0.4 s" in summary
        client = Client(port)
        client.connect()
        client.command(511, 0, 50_000)  # heartbeats at 20 Hz (wall)
        loop = Lockstep(client)
        loop.idle(9)  # 0.45 s: enough for 0.4
        assert client.arm().result == mavlink.MAV_RESULT_ACCEPTED
        while not any("crashed, disarmed" in m.text for m in client.texts):
            loop.step([HOVER] * 4, timeout_s=3.0)  # hover commands: it falls all the same
        assert any(m.text.startswith("CRASH: touchdown") for m in client.texts)
        hb = client.recv("HEARTBEAT", 2.0, lambda m: m.custom_mode == 5)  # CRASHED
        assert hb.system_status == mavlink.MAV_STATE_EMERGENCY
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        client.close()
        assert _stop(proc, signal.SIGTERM) == 0
        _, err = proc.communicate(timeout=10)
    lines = err.splitlines()
    events = [line for line in lines if line.startswith("offboard-sim: t ")]
    assert any(line.endswith("INFO: armed") for line in events)
    assert any("CRITICAL: CRASH: touchdown" in line for line in events)
    assert any(line.endswith("CRITICAL: crashed, disarmed") for line in events)
    assert lines[-1].startswith("offboard-sim: stopped at sim time")
    assert "arms accepted 1 / refused 0" in lines[-1]
    assert "crashes 1" in lines[-1]
    assert "failsafes 0" in lines[-1]
    assert "mode changes 1" in lines[-1]  # OFFBOARD -> CRASHED
    speed = float(lines[-1].split("touchdowns (m/s) ")[1].split(";")[0])
    assert speed > 5.0


def test_mode_and_fault_options() -> None:
    parser, _ = build_parser()
    args = parser.parse_args(
        [
            "serve",
            "--arm-stream-s",
            "1.5",
            "--land-descent-m-s",
            "0.4",
            "--motor-failure",
            "3@2.5",
            "--motor-failure",
            "1@4",
        ]
    )
    emu = emulator_config(args)
    assert (emu.arm_stream_s, emu.land_descent_m_s) == (1.5, 0.4)
    assert emu.motor_failures == ((3, 2.5), (1, 4.0))
    with pytest.raises(ConfigError, match="motor_failures"):
        emulator_config(parser.parse_args(["serve", "--motor-failure", "5@1"]))
    with pytest.raises(ConfigError, match="arm_stream_s"):
        emulator_config(parser.parse_args(["serve", "--arm-stream-s", "-1"]))


def test_bad_motor_failure_syntax_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    for bad in ("3", "x@1", "3@soon"):
        with pytest.raises(SystemExit) as exit_info:
            main(["--motor-failure", bad, "--listen", "udpin:127.0.0.1:0"])
        assert exit_info.value.code == 2
        assert "expected MOTOR@T_S" in capsys.readouterr().err


def test_bad_override_names_the_key(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--mass-scale", "-1", "--listen", "udpin:127.0.0.1:0"]) == 1
    assert "command-line options, key 'mass_scale'" in capsys.readouterr().err
    assert main(["serve", "--listen", "tcp:127.0.0.1:5760"]) == 1
    assert "listen_url" in capsys.readouterr().err


def test_bench_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--steps", "40"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["plant_rtf"] > 1.0
    assert figures["lockstep"]["round_trip_median_ms"] > 0.0
    assert figures["lockstep"]["speedup_x_realtime"] > 1.0
