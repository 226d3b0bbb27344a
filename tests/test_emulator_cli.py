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
from sim.cli import main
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


def test_lockstep_subprocess_is_20x_faster_than_real_time_and_logs(tmp_path: Path) -> None:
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
        assert speedup >= 20.0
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
