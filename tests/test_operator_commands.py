"""``offboard arm | disarm | takeoff | land | hold | clear`` against a scripted daemon.

Real UDP on 127.0.0.1 (ephemeral ports); the CLI runs in process through
``offboard.cli.main`` (once as a subprocess). Every wait is bounded.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from offboard.cli import main
from offboard.cliutil import EXIT_ERROR, EXIT_NO_ANSWER, EXIT_OK
from offboard.mavlink.messages import CommandAck, CommandLong, Peer, StatusText
from offboard.mavlink.messages.enums import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_IN_PROGRESS,
    MAV_RESULT_TEMPORARILY_REJECTED,
)
from offboard.operator.commands import RESEND_S
from tests.fake_daemon import DAEMON, VEHICLE, FakeDaemon, ack, text, vehicle_heartbeat

pytestmark = pytest.mark.usefixtures("cli_imported")

ROOT = Path(__file__).resolve().parents[1]
GCS = Peer(255, 190)


def accept_all(cmd: CommandLong, index: int) -> list[tuple[float, CommandAck]]:
    return [ack(cmd, MAV_RESULT_ACCEPTED)]


@pytest.mark.parametrize(
    ("argv", "command", "params"),
    [
        (["arm"], 400, (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
        (["arm", "--force"], 400, (1.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
        (["disarm"], 400, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
        (["disarm", "--force"], 400, (0.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
        (["takeoff", "--altitude", "4.5"], 22, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.5)),
        (["takeoff"], 22, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan)),
        (["land"], 21, (0.0,) * 7),
        (["hold"], 17, (0.0,) * 7),
        (["clear"], 31011, (0.0,) * 7),
    ],
)
def test_each_command_goes_out_as_the_contract_says_and_accepted_exits_0(
    argv: list[str],
    command: int,
    params: tuple[float, ...],
    capsys: pytest.CaptureFixture[str],
) -> None:
    with FakeDaemon(accept_all) as daemon:
        code = main([*argv, "--url", daemon.url])
        received = daemon.wait_commands(1, 1.0)
    out = capsys.readouterr().out
    assert code == EXIT_OK
    assert "MAV_RESULT_ACCEPTED" in out
    (first,) = received
    sent = first.command
    assert (sent.source, sent.target, sent.command, sent.confirmation) == (GCS, DAEMON, command, 0)
    assert sent.params[:6] == params[:6]
    if math.isnan(params[6]):
        assert math.isnan(sent.params[6])  # NaN: the daemon's default altitude
    else:
        assert sent.params[6] == params[6]


def test_arm_accepted_prints_the_command_and_result_by_name(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with FakeDaemon(accept_all) as daemon:
        assert main(["arm", "--url", daemon.url]) == EXIT_OK
    assert capsys.readouterr().out.splitlines() == [
        "MAV_CMD_COMPONENT_ARM_DISARM: MAV_RESULT_ACCEPTED"
    ]


def test_a_refusal_exits_1_and_shows_its_reason_not_the_replayed_old_text(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The daemon replays its latest STATUSTEXT to a new peer; the refusal's own reason comes
    just before the DENIED."""

    def refuse(cmd: CommandLong, index: int) -> list[tuple[float, object]]:
        return [text("arm refused: vehicle not landed"), ack(cmd, MAV_RESULT_DENIED)]

    old = StatusText(6, "takeoff complete")
    with FakeDaemon(refuse, replay=old) as daemon:
        started = time.monotonic()
        code = main(["arm", "--url", daemon.url])
        elapsed = time.monotonic() - started
    captured = capsys.readouterr()
    assert code == EXIT_ERROR
    assert "daemon: [WARNING] arm refused: vehicle not landed" in captured.out
    assert "takeoff complete" not in captured.out + captured.err
    assert (
        "offboard arm: refused: MAV_CMD_COMPONENT_ARM_DISARM: MAV_RESULT_DENIED"
        " (arm refused: vehicle not landed)"
    ) in captured.err
    assert elapsed < 1.0


def test_any_result_but_accepted_is_a_refusal(capsys: pytest.CaptureFixture[str]) -> None:
    def busy(cmd: CommandLong, index: int) -> list[tuple[float, CommandAck]]:
        return [ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)]

    with FakeDaemon(busy) as daemon:
        assert main(["takeoff", "--url", daemon.url]) == EXIT_ERROR
    assert "MAV_CMD_NAV_TAKEOFF: MAV_RESULT_TEMPORARILY_REJECTED" in capsys.readouterr().err


def test_no_daemon_exits_with_the_timeout_code_within_the_bound(
    silent_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    started = time.monotonic()
    code = main(["land", "--url", silent_url, "--timeout", "1"])
    elapsed = time.monotonic() - started
    err = capsys.readouterr().err
    assert code == EXIT_NO_ANSWER
    assert 1.0 <= elapsed < 1.5
    assert f"offboard land: timeout: no answer from the daemon at {silent_url} in 1 s" in err


def test_the_default_timeout_is_6_s_and_the_message_names_the_url(
    silent_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    started = time.monotonic()
    code = main(["hold", "--url", silent_url])
    elapsed = time.monotonic() - started
    assert code == EXIT_NO_ANSWER
    assert 6.0 <= elapsed < 6.5
    assert f"no answer from the daemon at {silent_url} in 6 s" in capsys.readouterr().err


def test_a_dropped_command_is_re_sent_with_the_confirmation_incremented(
    capsys: pytest.CaptureFixture[str],
) -> None:
    def drop_the_first(cmd: CommandLong, index: int) -> list[tuple[float, CommandAck]]:
        return [] if index == 0 else [ack(cmd, MAV_RESULT_ACCEPTED)]

    with FakeDaemon(drop_the_first) as daemon:
        code = main(["arm", "--url", daemon.url])
        received = daemon.wait_commands(2, 1.0)
    assert code == EXIT_OK
    assert [r.command.confirmation for r in received] == [0, 1]
    assert received[0].command.params == received[1].command.params
    assert received[1].at_s - received[0].at_s == pytest.approx(RESEND_S, abs=0.2)
    assert "MAV_RESULT_ACCEPTED" in capsys.readouterr().out


def test_an_unanswering_daemon_gets_re_sends_until_the_timeout(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A daemon that says nothing at all: the first send waits out the 0.3 s settle."""
    with FakeDaemon() as daemon:
        code = main(["clear", "--url", daemon.url, "--timeout", "3.5"])
        received = daemon.wait_commands(3, 0.5)
    assert code == EXIT_NO_ANSWER
    assert [r.command.confirmation for r in received] == [0, 1, 2]
    assert "MAV_CMD_USER_2 sent 3 times" in capsys.readouterr().err


def test_the_command_goes_out_as_soon_as_the_daemon_relays_to_us() -> None:
    """Relayed vehicle telemetry means the daemon has heard us: no need to wait the settle."""
    with FakeDaemon(accept_all) as daemon:
        daemon.stream("vehicle", vehicle_heartbeat(1, armed=False), VEHICLE)
        started = time.monotonic()
        assert main(["arm", "--url", daemon.url]) == EXIT_OK
        (first,) = daemon.wait_commands(1, 0.5)
    assert first.at_s - started < 0.2


def test_a_slow_answer_wins_over_the_re_send(capsys: pytest.CaptureFixture[str]) -> None:
    """ARM is answered once the vehicle answered (up to ~3 s): the re-send at 1.5 s does not
    change the outcome."""

    def slow(cmd: CommandLong, index: int) -> list[tuple[float, object]]:
        if index > 0:
            return []
        return [text("arming", severity=6, delay_s=0.5), ack(cmd, MAV_RESULT_ACCEPTED, 2.2)]

    with FakeDaemon(slow) as daemon:
        started = time.monotonic()
        code = main(["arm", "--url", daemon.url])
        elapsed = time.monotonic() - started
    out = capsys.readouterr().out.splitlines()
    assert code == EXIT_OK
    assert 2.2 <= elapsed < 2.8
    assert out == ["daemon: [INFO] arming", "MAV_CMD_COMPONENT_ARM_DISARM: MAV_RESULT_ACCEPTED"]


def test_in_progress_stops_the_re_sends_until_the_final_answer() -> None:
    def in_progress(cmd: CommandLong, index: int) -> list[tuple[float, CommandAck]]:
        return [ack(cmd, MAV_RESULT_IN_PROGRESS), ack(cmd, MAV_RESULT_ACCEPTED, 2.0)]

    with FakeDaemon(in_progress) as daemon:
        assert main(["takeoff", "--url", daemon.url]) == EXIT_OK
        received = daemon.wait_commands(1, 0.5)
    assert len(received) == 1


def test_an_answer_for_another_ground_station_is_not_ours() -> None:
    def answer_someone_else(cmd: CommandLong, index: int) -> list[tuple[float, CommandAck]]:
        return [(0.0, CommandAck(DAEMON, Peer(255, 1), cmd.command, MAV_RESULT_ACCEPTED))]

    with FakeDaemon(answer_someone_else) as daemon:
        assert main(["land", "--url", daemon.url, "--timeout", "1"]) == EXIT_NO_ANSWER


def test_the_command_line_as_a_process(silent_url: str) -> None:
    """The console entry point, bad arguments and a bad URL."""

    def offboard(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "offboard.cli", *args],
            capture_output=True,
            text=True,
            timeout=20,
            cwd=ROOT,
            check=False,
        )

    timeout = offboard("disarm", "--url", silent_url, "--timeout", "0.5")
    assert timeout.returncode == EXIT_NO_ANSWER
    assert f"no answer from the daemon at {silent_url} in 0.5 s" in timeout.stderr
    assert offboard("takeoff", "--altitude", "-3").returncode == 2
    bad_url = offboard("arm", "--url", "tcpin:127.0.0.1:5760")  # a server form
    assert bad_url.returncode == EXIT_ERROR
    assert "unsupported MAVLink URL" in bad_url.stderr
