"""``offboard mission watch`` and ``mission status`` against a scripted daemon: bounded waits,
progress lines with the mission state, the distance and the ETA."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator

import pytest

from offboard.cli import main
from offboard.cliutil import EXIT_NO_ANSWER, EXIT_OK
from offboard.mavlink.messages import NamedValueFloat, StatusText
from offboard.mavlink.messages.mission import CurrentOut, ReachedOut
from tests.fake_daemon import FakeDaemon, daemon_heartbeat

pytestmark = pytest.mark.usefixtures("cli_imported")

ACTIVE, COMPLETE = 3, 5  # MISSION_STATE


Later = Callable[[float, Callable[[], None]], None]


@pytest.fixture
def later() -> Iterator[Later]:
    """``later(delay_s, action)``: run ``action`` in a timer thread (cancelled at the end)."""
    timers: list[threading.Timer] = []

    def schedule(delay_s: float, action: Callable[[], None]) -> None:
        timers.append(threading.Timer(delay_s, action))
        timers[-1].start()

    yield schedule
    for timer in timers:
        timer.cancel()


def fly(daemon: FakeDaemon, seq: int, total: int, state: int, dist: float, eta: float) -> None:
    daemon.stream("mission", CurrentOut(seq, total, state, 1, 0))
    daemon.stream("wp_dist", NamedValueFloat(0, "wp_dist", dist))
    daemon.stream("wp_eta", NamedValueFloat(0, "wp_eta", eta))


def test_watch_gives_up_without_a_daemon_within_its_timeout(
    silent_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    started = time.monotonic()
    code = main(["mission", "watch", "--connect", silent_url, "--timeout", "1"])
    elapsed = time.monotonic() - started
    assert code == EXIT_NO_ANSWER
    assert 1.0 <= elapsed < 1.5
    err = capsys.readouterr().err
    assert f"offboard mission: timeout: no message from the daemon at {silent_url} in 1 s" in err


def test_watch_gives_up_when_the_daemon_falls_silent(
    later: Later, capsys: pytest.CaptureFixture[str]
) -> None:
    with FakeDaemon(period_s=0.2) as daemon:
        daemon.stream("hb", daemon_heartbeat(6, armed=True))
        fly(daemon, 0, 3, ACTIVE, 8.0, 4.0)
        daemon.send_later(0.6, StatusText(4, "link to the vehicle lost"))

        def go_away() -> None:
            for key in ("hb", "mission", "wp_dist", "wp_eta"):
                daemon.stream(key, None)

        later(0.7, go_away)
        started = time.monotonic()
        code = main(["mission", "watch", "--url", daemon.url, "--timeout", "1"])
        elapsed = time.monotonic() - started
    captured = capsys.readouterr()
    assert code == EXIT_NO_ANSWER
    assert 1.3 < elapsed < 2.3  # the last message at 0.6-0.7 s, then 1 s of silence
    assert captured.out.splitlines() == [
        "item 0/3, active, 8.0 m to go, ETA 4.0 s",
        "daemon: [WARNING] link to the vehicle lost",
    ]
    assert "no message from the daemon" in captured.err


def test_watch_prints_progress_until_the_mission_completes(
    later: Later, capsys: pytest.CaptureFixture[str]
) -> None:
    with FakeDaemon(period_s=0.25) as daemon:
        fly(daemon, 0, 2, ACTIVE, 3.0, 1.5)
        later(0.6, lambda: fly(daemon, 0, 2, ACTIVE, 1.0, 0.5))
        later(1.1, lambda: daemon.send_later(0.0, ReachedOut(0)))
        later(1.1, lambda: fly(daemon, 1, 2, ACTIVE, 4.0, 2.0))
        later(1.7, lambda: daemon.send_later(0.0, ReachedOut(1)))
        later(1.7, lambda: fly(daemon, 1, 2, COMPLETE, 0.0, 0.0))
        started = time.monotonic()
        code = main(["mission", "watch", "--connect", daemon.url])
        elapsed = time.monotonic() - started
    lines = capsys.readouterr().out.splitlines()
    assert code == EXIT_OK
    assert elapsed < 3.0
    assert lines[0] == "item 0/2, active, 3.0 m to go, ETA 1.5 s"
    assert "item 0/2, active, 1.0 m to go, ETA 0.5 s" in lines
    assert lines.index("item 0 reached") < lines.index("item 1/2, active, 4.0 m to go, ETA 2.0 s")
    assert lines[-3:] == [
        "item 1 reached",
        "item 1/2, complete",  # distance and ETA only while the mission flies
        "mission complete",
    ]
    assert len(lines) == len(set(lines))  # a line is printed when something changed


def test_status_shows_state_total_distance_and_eta(capsys: pytest.CaptureFixture[str]) -> None:
    with FakeDaemon(period_s=0.2) as daemon:
        fly(daemon, 1, 3, ACTIVE, 7.5, 3.0)
        assert main(["mission", "status", "--connect", daemon.url]) == EXIT_OK
    assert capsys.readouterr().out.splitlines() == [
        "item 1/3, active, 7.5 m to go, ETA 3.0 s (in mission mode)"
    ]


def test_status_of_a_mission_not_flying_has_no_distance(
    capsys: pytest.CaptureFixture[str],
) -> None:

    with FakeDaemon(period_s=0.2) as daemon:
        daemon.stream("mission", CurrentOut(0, 4, 2, 1, 0))  # NOT_STARTED: no wp_dist stream
        started = time.monotonic()
        assert main(["mission", "status", "--connect", daemon.url]) == EXIT_OK
        assert time.monotonic() - started < 1.0
    assert capsys.readouterr().out.splitlines() == ["item 0/4, not started (in mission mode)"]
