"""Full loop over UDP loopback: ``offboard-sim`` and ``offboard run`` as separate processes.

Every test runs on ephemeral ports, is bounded in time and waits on events (daemon log
lines, the summary line, the notify socket), not on blind sleeps. Figures are printed (run
with ``-s`` to see them).
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.loop_harness import (
    Proc,
    is_transition,
    json_event,
    read_flight_log,
    start_daemon,
    start_emulator,
    summary_of,
    wait_for_commanded_ticks,
    write_config,
)

TILT_LIMIT_DEG = 5.0
TILT_TOLERANCE_DEG = 0.5


@pytest.fixture
def procs() -> Iterator[list[Proc]]:
    """Processes to clean up whatever happens."""
    started: list[Proc] = []
    yield started
    for proc in started:
        proc.stop(5.0)


def lockstep_config(tmp_path: Path, reference: dict[str, Any], profile: str = "flight") -> Path:
    return write_config(
        tmp_path / "offboard.yaml",
        {
            "profile": profile,
            "daemon": {"clock": "lockstep"},
            "link": {"gcs_url": "none"},
            "reference": reference,
            "mission": {"storage_path": str(tmp_path / "mission.json")},
        },
    )


def floats(rows: list[dict[str, str]], key: str) -> list[float]:
    return [float(r[key]) for r in rows]


def altitude_m(row: dict[str, str]) -> float:
    """Height above the origin, m (the log is NED: down_m is minus it)."""
    return -float(row["down_m"])


def commanded(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [r for r in rows if r["verdict"] == "command" and r["rung"] != "none"]


def max_tilt_deg(rows: list[dict[str, str]]) -> float:
    return max(max(abs(float(r["roll_deg"])), abs(float(r["pitch_deg"]))) for r in rows)


def fly_lockstep(
    tmp_path: Path,
    procs: list[Proc],
    reference: dict[str, Any],
    duration_s: float,
    emulator_args: tuple[str, ...] = (),
    profile: str = "flight",
) -> tuple[list[dict[str, str]], dict[str, Any]]:
    emulator, port = start_emulator(lockstep=True, extra=emulator_args)
    procs.append(emulator)
    log_dir = tmp_path / "logs"
    daemon = start_daemon(
        lockstep_config(tmp_path, reference, profile),
        port,
        log_dir,
        extra=("--duration", str(duration_s), "--max-wall", "60"),
    )
    procs.append(daemon)
    summary = summary_of(daemon, timeout_s=90.0)
    assert daemon.wait(10.0) == 0
    return read_flight_log(log_dir), summary


def test_lockstep_x_step(tmp_path: Path, procs: list[Proc]) -> None:
    reference = {
        "kind": "steps",
        "position_m": [0.0, 0.0, 10.0],
        "steps": [{"at_s": 1.0, "output": "x", "value": 10.0}],
    }
    rows, summary = fly_lockstep(tmp_path, procs, reference, 25.0)
    flown = commanded(rows)
    assert summary["flight_time_s"] == pytest.approx(25.0, abs=0.06)
    assert len(flown) >= 490
    x = floats(flown, "north_m")
    overshoot = (max(x) - 10.0) / 10.0
    tail = [r for r in flown if float(r["t_s"]) >= 20.0]
    tilt = max_tilt_deg(flown)
    print(
        f"\nlockstep x step: final x {x[-1]:.3f} m, overshoot {overshoot * 100:.1f} %, "
        f"max tilt {tilt:.2f} deg, RTF {summary['real_time_factor']:.1f}, "
        f"latency p50 {summary['latency_p50_ms']:.3f} ms p99 {summary['latency_p99_ms']:.3f} ms"
    )
    assert all(abs(float(r["north_m"]) - 10.0) < 0.1 for r in tail)
    assert all(abs(altitude_m(r) - 10.0) < 0.1 for r in flown)
    assert overshoot < 0.10
    assert tilt <= TILT_LIMIT_DEG + TILT_TOLERANCE_DEG


def test_lockstep_helix(tmp_path: Path, procs: list[Proc]) -> None:
    reference = {
        "kind": "helix",
        "position_m": [0.0, 0.0, 10.0],
        "helix_radius_m": 2.0,
        "helix_omega_rad_s": 0.2,
        "helix_climb_rate_m_s": 0.2,
    }
    rows, summary = fly_lockstep(tmp_path, procs, reference, 30.0)
    flown = commanded(rows)
    after = [r for r in flown if float(r["t_s"]) >= 10.0]
    assert len(after) >= 390
    axes = ("north", "east", "down")
    sq = [sum((float(r[f"{a}_m"]) - float(r[f"ref_{a}_m"])) ** 2 for a in axes) for r in after]
    rms_m = math.sqrt(sum(sq) / len(sq))
    tilt = max_tilt_deg(flown)
    print(
        f"\nlockstep helix: RMS after 10 s {rms_m * 100:.3f} cm, max tilt {tilt:.2f} deg, "
        f"RTF {summary['real_time_factor']:.1f}"
    )
    assert rms_m <= 0.02
    assert tilt <= TILT_LIMIT_DEG + TILT_TOLERANCE_DEG
    # It climbed: the helix rises 0.2 m/s.
    assert altitude_m(flown[-1]) == pytest.approx(10.0 + 0.2 * 30.0, abs=0.1)


def test_lockstep_gust_relaxed_qp_takes_over(tmp_path: Path, procs: list[Proc]) -> None:
    reference = {"kind": "hold", "position_m": [0.0, 0.0, 10.0]}
    gust = "3.0:0.2:0,0,0:6,0,0"  # 6 N m roll torque for 0.2 s at t = 3 s
    # The paper's tuning: its hard QP goes infeasible under the gust (the ladder's rung 2).
    rows, summary = fly_lockstep(tmp_path, procs, reference, 12.0, ("--gust", gust), "paper")
    flown = commanded(rows)
    statuses = [r["rung"] for r in flown]
    relaxed = statuses.count("relaxed")
    peak_roll_deg = max(abs(float(r["roll_deg"])) for r in flown)
    print(
        f"\ngust: peak roll {peak_roll_deg:.2f} deg, relaxed ticks {relaxed}, "
        f"shifted {statuses.count('shifted')}, fallback {statuses.count('fallback')}, "
        f"counters {summary['counters']}"
    )
    assert peak_roll_deg > TILT_LIMIT_DEG
    assert relaxed >= 1
    assert summary["counters"].get("rung_relaxed", 0) >= 1
    assert "verdict_handover" not in summary["counters"]
    # No crash: it flew to the end and came back to hover, level.
    assert float(flown[-1]["t_s"]) == pytest.approx(12.0, abs=0.06)
    end = flown[-1]
    assert abs(float(end["roll_deg"])) < 1.0
    assert abs(altitude_m(end) - 10.0) < 0.3
    assert abs(float(end["east_m"])) < 1.0
    assert statuses[-1] == "optimal"


def realtime_config(tmp_path: Path) -> Path:
    """A real-time daemon config with no GCS link and its mission store in ``tmp_path``."""
    return write_config(
        tmp_path / "offboard.yaml",
        {
            "daemon": {"clock": "realtime"},
            "link": {"gcs_url": "none"},
            "mission": {"storage_path": str(tmp_path / "mission.json")},
        },
    )


def test_realtime_hover_and_jitter(tmp_path: Path, procs: list[Proc]) -> None:
    emulator, port = start_emulator(lockstep=False)
    procs.append(emulator)
    config = realtime_config(tmp_path)
    log_dir = tmp_path / "logs"
    daemon = start_daemon(config, port, log_dir, extra=("--duration", "5", "--max-wall", "30"))
    procs.append(daemon)
    summary = summary_of(daemon, timeout_s=40.0)
    assert daemon.wait(10.0) == 0
    rows = commanded(read_flight_log(log_dir))
    z = [altitude_m(r) for r in rows]
    drift_m = max(abs(v - 10.0) for v in z)
    horizontal_m = max(math.hypot(float(r["north_m"]), float(r["east_m"])) for r in rows)
    print(
        f"\nrealtime hover: {len(rows)} ticks, max |z - 10| {drift_m * 100:.2f} cm, "
        f"horizontal {horizontal_m * 100:.2f} cm, jitter p50 {summary['jitter_p50_ms']:.2f} "
        f"ms p99 {summary['jitter_p99_ms']:.2f} ms max {summary['jitter_max_ms']:.2f} ms, "
        f"overruns {summary['overruns']}, counters {summary['counters']}"
    )
    assert len(rows) >= 90  # 5 s at 20 Hz, a few ticks lost to a noisy machine at most
    assert drift_m < 0.05
    assert horizontal_m < 0.05
    assert summary["jitter_p99_ms"] is not None
    assert summary["jitter_p99_ms"] < 25.0  # half a period, on a shared 2-core machine
    # A starved emulator on a loaded machine may trip the 150 ms staleness once; it must
    # not be the normal state of affairs.
    assert summary["counters"].get("verdict_handover", 0) <= 1


def test_emulator_killed_mid_flight_and_back(tmp_path: Path, procs: list[Proc]) -> None:
    emulator, port = start_emulator(lockstep=False)
    procs.append(emulator)
    config = realtime_config(tmp_path)
    daemon = start_daemon(config, port, tmp_path / "logs", extra=("--max-wall", "40"))
    procs.append(daemon)
    daemon.stderr.wait_for(is_transition("command"), timeout_s=20.0)
    # Fly a second (20 commanded ticks in the flight log), then kill the vehicle.
    wait_for_commanded_ticks(tmp_path / "logs", 20, timeout_s=10.0)
    killed_s = time.monotonic()
    emulator.kill()
    line = daemon.stderr.wait_for(
        lambda s: is_transition("handover")(s) and float(json_event(s)["monotonic_s"]) > killed_s,
        timeout_s=5.0,
    )
    event = json_event(line) or {}
    detect_after_kill_s = float(event["monotonic_s"]) - killed_s
    state_age_s = float(event["state_age_s"])
    print(
        f"\nloss detected {detect_after_kill_s * 1e3:.0f} ms after the kill, "
        f"{state_age_s * 1e3:.0f} ms after the last state ({event['reason']})"
    )
    assert "stale_state" in event["reason"]
    assert state_age_s <= 3 * 0.05 + 0.03
    assert detect_after_kill_s <= 3 * 0.05 + 0.03
    assert daemon.popen.poll() is None  # keeps running
    # The vehicle comes back on the same port, disarmed: the daemon sees it (standby, idle
    # commands streaming) and does not arm it by itself: only once per run (arm_on_start).
    back, _ = start_emulator(port=port, lockstep=False)
    procs.append(back)
    daemon.stderr.wait_for(
        lambda s: (
            (json_event(s) or {}).get("msg") == "session"
            and (json_event(s) or {}).get("to") == "standby"
        ),
        timeout_s=10.0,
    )
    with pytest.raises(TimeoutError):
        daemon.stderr.wait_for(lambda s: (json_event(s) or {}).get("to") == "arming", timeout_s=3.0)
    assert daemon.stop(10.0) == 0
    summary = summary_of(daemon, timeout_s=5.0)
    assert summary["counters"]["fault_stale_state"] >= 1
    assert summary["counters"]["session_arming"] == 1
    assert summary["session_state"] == "standby"


def test_notify_socket_sees_ready_watchdog_stopping(tmp_path: Path, procs: list[Proc]) -> None:
    sock_path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(sock_path))
    sock.settimeout(15.0)
    try:
        emulator, port = start_emulator(lockstep=False)
        procs.append(emulator)
        config = write_config(
            tmp_path / "offboard.yaml",
            {
                "daemon": {"clock": "realtime"},
                "link": {"gcs_url": "none"},
                "mission": {"storage_path": str(tmp_path / "mission.json")},
            },
        )
        env = {"NOTIFY_SOCKET": str(sock_path), "WATCHDOG_USEC": "400000"}
        daemon = start_daemon(config, port, tmp_path / "logs", env=env)
        procs.append(daemon)
        seen: list[str] = []
        while seen.count("WATCHDOG=1") < 3:
            seen += sock.recv(4096).decode().split("\n")
        assert "READY=1" in seen
        ready_at = seen.index("READY=1")
        assert "WATCHDOG=1" in seen[ready_at:]
        assert daemon.stop(10.0) == 0
        while "STOPPING=1" not in seen:
            seen += sock.recv(4096).decode().split("\n")
        statuses = [s for s in seen if s.startswith("STATUS=")]
        print(f"\nnotify: {len(seen)} assignments, statuses {statuses}")
        assert any(s.startswith("STATUS=standby") for s in statuses)  # the session state
    finally:
        sock.close()


def test_bad_config_fails_clearly(tmp_path: Path) -> None:
    config = write_config(tmp_path / "bad.yaml", {"daemon": {"clock": "sometimes"}})
    proc = start_daemon(config, 9, tmp_path / "logs")
    assert proc.wait(20.0) == 1
    proc.stderr.wait_for(lambda s: "daemon.clock" in s and "bad.yaml" in s, timeout_s=5.0)


def test_bad_urls_fail_clearly(tmp_path: Path) -> None:
    config = write_config(tmp_path / "ok.yaml", {"link": {"gcs_url": "none"}})
    proc = start_daemon(config, 9, tmp_path / "logs", extra=("--vehicle-url", "tcp:1.2.3.4"))
    assert proc.wait(20.0) == 1
    proc.stderr.wait_for(
        lambda s: "unsupported MAVLink URL" in s and "serial:/dev/ttyXXX:BAUD" in s,
        timeout_s=5.0,
    )
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    try:
        gcs = f"udpin:127.0.0.1:{busy.getsockname()[1]}"
        proc = start_daemon(config, 9, tmp_path / "logs", extra=("--gcs-url", gcs))
        assert proc.wait(20.0) == 1
        proc.stderr.wait_for(lambda s: "cannot open" in s, timeout_s=5.0)
    finally:
        busy.close()
