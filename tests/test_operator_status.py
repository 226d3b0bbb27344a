"""``offboard status`` against a scripted daemon over real UDP (127.0.0.1, ephemeral ports)."""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Iterator

import pytest

from offboard.cli import main
from offboard.cliutil import EXIT_NO_ANSWER, EXIT_OK
from offboard.mavlink.messages import DebugVect, NamedValueFloat, StatusText
from offboard.mavlink.messages.mission import CurrentOut
from tests.fake_daemon import (
    VEHICLE,
    FakeDaemon,
    attitude,
    daemon_heartbeat,
    position,
    vehicle_heartbeat,
)

pytestmark = pytest.mark.usefixtures("cli_imported")

HOLD = 5  # SESSION_MODE_NUMBERS[SessionState.HOLD]
OFFBOARD = 1  # GenericMode.OFFBOARD
ROLL, PITCH = 0.1, -0.05


def script(daemon: FakeDaemon, mission: bool = True) -> None:
    """A vehicle holding at north 1, east 5, 10 m up, flying item 2 of 4."""
    daemon.stream("hb", daemon_heartbeat(HOLD, armed=True))
    daemon.stream("vehicle hb", vehicle_heartbeat(OFFBOARD, armed=True), VEHICLE)
    daemon.stream("position", position(1.0, 5.0, -10.0, (0.5, -0.25, 0.125)), VEHICLE)
    daemon.stream("attitude", attitude(ROLL, PITCH, math.pi / 2), VEHICLE)
    daemon.stream("mpc", DebugVect("mpc", 0, 0.031, 0.0, 1.0))  # rung 1: relaxed
    if mission:
        daemon.stream("mission", CurrentOut(2, 4, 3, 1, 0))  # MISSION_STATE_ACTIVE
        daemon.stream("wp_dist", NamedValueFloat(0, "wp_dist", 12.5))
        daemon.stream("wp_eta", NamedValueFloat(0, "wp_eta", 4.5))


@pytest.fixture
def daemon() -> Iterator[FakeDaemon]:
    with FakeDaemon(replay=StatusText(4, "gusts above 8 m/s")) as fake:
        script(fake)
        yield fake


def test_status_once_prints_every_field_decoded(
    daemon: FakeDaemon, capsys: pytest.CaptureFixture[str]
) -> None:
    started = time.monotonic()
    assert main(["status", "--url", daemon.url]) == EXIT_OK
    assert time.monotonic() - started < 1.0  # everything came: no waiting out the timeout
    out = capsys.readouterr().out
    lines = {line[:11].strip(): line[11:] for line in out.splitlines()}
    assert lines["link"].startswith("daemon heard ")
    assert "vehicle heartbeat relayed" in lines["link"]
    assert lines["session"] == "hold, armed (MAV_STATE_ACTIVE)"
    assert lines["vehicle"] == "offboard, armed"
    assert lines["controller"] == "relaxed (solve 0.031 ms, slack 0)"
    assert lines["position"] == "north 1.00, east 5.00, down -10.00 m"
    assert lines["velocity"] == "north 0.50, east -0.25, down 0.12 m/s"
    tilt = math.degrees(math.acos(math.cos(ROLL) * math.cos(PITCH)))
    assert lines["attitude"] == f"tilt {tilt:.1f} deg, heading 90.0 deg"
    assert lines["mission"] == "item 2/4, active, 12.5 m to go, ETA 4.5 s"
    assert lines["last text"].startswith("daemon: [WARNING] gusts above 8 m/s (")
    assert "stale" not in out


def test_status_json_is_one_object_with_the_fields_decoded(
    daemon: FakeDaemon, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["status", "--url", daemon.url, "--json"]) == EXIT_OK
    report = json.loads(capsys.readouterr().out)
    assert report["daemon_heard"] is True
    assert report["vehicle_heard"] is True
    assert report["session"] == "hold"
    assert report["armed"] is True
    assert report["system_status"] == "MAV_STATE_ACTIVE"
    assert report["vehicle_mode"] == "offboard"
    assert report["rung"] == "relaxed"
    assert report["position_ned_m"] == {"north": 1.0, "east": 5.0, "down": -10.0}
    assert report["velocity_ned_m_s"] == {"north": 0.5, "east": -0.25, "down": 0.125}
    expected_tilt = math.degrees(math.acos(math.cos(ROLL) * math.cos(PITCH)))
    assert report["tilt_deg"] == pytest.approx(expected_tilt, abs=0.01)
    assert report["heading_deg"] == pytest.approx(90.0)
    assert report["mission"] == {
        "seq": 2,
        "total": 4,
        "state": "active",
        "distance_m": 12.5,
        "eta_s": 4.5,
    }
    assert report["last_statustext"] == {
        "sender": "daemon",
        "severity": "MAV_SEVERITY_WARNING",
        "text": "gusts above 8 m/s",
    }
    assert report["stale"] == []
    assert set(report["age_s"]) == {
        "daemon", "vehicle", "controller", "position", "attitude", "mission", "last_text",
    }  # fmt: skip
    assert all(0.0 <= age < 1.0 for age in report["age_s"].values())


def test_a_position_at_the_origin_reads_without_negative_zeros(
    daemon: FakeDaemon, capsys: pytest.CaptureFixture[str]
) -> None:
    daemon.stream("position", position(-0.0, -0.001, -10.0), VEHICLE)
    assert main(["status", "--url", daemon.url]) == EXIT_OK
    assert "position   north 0.00, east 0.00, down -10.00 m" in capsys.readouterr().out


def test_no_daemon_exits_non_zero_within_the_timeout(
    silent_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    started = time.monotonic()
    code = main(["status", "--url", silent_url, "--timeout", "1"])
    elapsed = time.monotonic() - started
    captured = capsys.readouterr()
    assert code == EXIT_NO_ANSWER
    assert 1.0 <= elapsed < 1.5
    assert f"no HEARTBEAT from the daemon at {silent_url} in 1 s" in captured.err
    assert f"daemon not heard at {silent_url}" in captured.out


def test_without_a_mission_stream_status_waits_one_period_not_the_timeout(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with FakeDaemon() as fake:
        script(fake, mission=False)
        started = time.monotonic()
        assert main(["status", "--url", fake.url, "--timeout", "3", "--json"]) == EXIT_OK
        elapsed = time.monotonic() - started
    report = json.loads(capsys.readouterr().out)
    assert 1.0 < elapsed < 2.0
    assert report["mission"] is None
    assert report["position_ned_m"]["east"] == 5.0


def test_watch_reprints_and_marks_a_stopped_stream_stale(
    daemon: FakeDaemon, capsys: pytest.CaptureFixture[str]
) -> None:
    stop = threading.Timer(0.5, daemon.stream, ("position", None))
    stop.start()
    try:
        argv = ["status", "--url", daemon.url, "--watch", "--interval", "0.4", "--duration", "2.6"]
        started = time.monotonic()
        assert main([*argv, "--json"]) == EXIT_OK
        elapsed = time.monotonic() - started
    finally:
        stop.cancel()
    reports = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert 2.2 < elapsed < 3.0
    assert len(reports) >= 5
    assert "position" not in reports[0]["stale"]
    assert reports[-1]["stale"] == ["position"]  # the rest kept streaming
    assert reports[-1]["age_s"]["position"] > 1.0
    assert reports[-1]["position_ned_m"]["east"] == 5.0  # the last one heard, marked stale


def test_watch_as_text_marks_stale_lines(
    daemon: FakeDaemon, capsys: pytest.CaptureFixture[str]
) -> None:
    daemon.stream("attitude", None)  # never heard
    stop = threading.Timer(0.3, daemon.stream, ("mpc", None))  # heard, then stops
    stop.start()
    try:
        argv = ["status", "--url", daemon.url, "--watch", "--interval", "0.5", "--duration", "3.9"]
        assert main(argv) == EXIT_OK
    finally:
        stop.cancel()
    blocks = capsys.readouterr().out.split("-- ")[1:]
    assert len(blocks) >= 7
    assert all("attitude   not heard" in block for block in blocks)
    assert "[stale" not in blocks[0]
    (stale,) = [line for line in blocks[-1].splitlines() if "[stale" in line]
    assert stale.startswith("controller relaxed (solve 0.031 ms, slack 0)  [stale, 3.")


def test_watch_with_no_daemon_ends_non_zero(
    silent_url: str, capsys: pytest.CaptureFixture[str]
) -> None:

    argv = ["status", "--url", silent_url, "--watch", "--interval", "0.3", "--duration", "1"]
    started = time.monotonic()
    assert main([*argv, "--timeout", "0.5"]) == EXIT_NO_ANSWER
    assert time.monotonic() - started < 1.5
    assert silent_url in capsys.readouterr().err
