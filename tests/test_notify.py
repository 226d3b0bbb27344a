"""The sd_notify datagram protocol against a fake notify socket, and the systemd unit."""

from __future__ import annotations

import os
import shutil
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from offboard.io.notify import Notifier, socket_address
from tests.test_service_unit import verify as verify_installed

UNIT = Path(__file__).resolve().parents[1] / "config" / "offboard.service"


@pytest.fixture
def notify_socket(tmp_path: Path) -> Iterator[tuple[str, socket.socket]]:
    """A real AF_UNIX datagram socket standing in for systemd's."""
    path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(2.0)
    yield str(path), sock
    sock.close()


def receive(sock: socket.socket) -> list[str]:
    return sock.recv(4096).decode().split("\n")


def test_messages_reach_the_socket(notify_socket: tuple[str, socket.socket]) -> None:
    path, sock = notify_socket
    n = Notifier.from_environ({"NOTIFY_SOCKET": path})
    assert n.enabled
    assert n.ready("link up")
    assert receive(sock) == ["READY=1", "STATUS=link up"]
    assert n.status("flying")
    assert receive(sock) == ["STATUS=flying"]
    assert n.watchdog(0.0)
    assert receive(sock) == ["WATCHDOG=1"]
    assert n.stopping()
    assert receive(sock) == ["STOPPING=1"]
    assert n.sent == 4
    n.close()


def test_watchdog_is_rate_limited_to_half_the_interval(
    notify_socket: tuple[str, socket.socket],
) -> None:
    path, sock = notify_socket
    n = Notifier.from_environ({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"})
    assert n.watchdog_interval_s == pytest.approx(2.0)
    sent = [n.watchdog(t * 0.05) for t in range(61)]  # 3 s of 20 Hz ticks
    assert sum(sent) == 4  # at 0, 1, 2, 3 s
    for _ in range(4):
        assert receive(sock) == ["WATCHDOG=1"]


def test_watchdog_pid_for_another_process_disables_the_interval(
    notify_socket: tuple[str, socket.socket],
) -> None:
    path, _ = notify_socket
    env = {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1"}
    n = Notifier.from_environ(env, pid=os.getpid())
    assert n.watchdog_interval_s is None


def test_abstract_namespace_socket() -> None:
    name = f"offboard-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(b"\0" + name.encode())
    sock.settimeout(2.0)
    try:
        assert socket_address("@" + name) == b"\0" + name.encode()
        n = Notifier.from_environ({"NOTIFY_SOCKET": "@" + name})
        assert n.ready()
        assert receive(sock) == ["READY=1"]
        n.close()
    finally:
        sock.close()


def test_without_socket_everything_is_a_no_op() -> None:
    n = Notifier.from_environ({})
    assert not n.enabled
    assert not n.ready()
    assert not n.watchdog(0.0)
    assert n.sent == 0


def test_bad_values_disable_rather_than_fail() -> None:
    n = Notifier.from_environ({"NOTIFY_SOCKET": "relative/path", "WATCHDOG_USEC": "soon"})
    assert not n.enabled
    assert n.watchdog_interval_s is None
    with pytest.raises(ValueError, match="absolute path"):
        socket_address("")


def test_a_vanished_socket_is_counted_not_raised(tmp_path: Path) -> None:
    n = Notifier.from_environ({"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert not n.ready()
    assert n.errors == 1


def test_unit_declares_the_service_contract() -> None:
    text = UNIT.read_text()
    for line in (
        "Type=notify",
        "Restart=on-failure",
        "User=offboard",
        "ConfigurationDirectory=offboard",
    ):
        assert line in text.splitlines()
    assert any(line.startswith("WatchdogSec=") for line in text.splitlines())
    assert "--config /etc/offboard/" in text


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not found")
def test_systemd_analyze_verify(tmp_path: Path) -> None:
    """Verified as installed: under an alternate root that has its ExecStart (this container
    has no /opt/offboard; tests/test_service_unit.py verifies the generated unit too)."""
    proc = verify_installed(UNIT.read_text(), tmp_path)
    complaints = [line for line in proc.stderr.splitlines() if "offboard.service" in line]
    assert proc.returncode == 0, proc.stderr
    assert complaints == []


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not found")
def test_systemd_analyze_rejects_a_broken_unit(tmp_path: Path) -> None:
    """The verify test above can fail: a broken copy of the unit is refused."""
    proc = verify_installed(UNIT.read_text().replace("Type=notify", "Type=bogus"), tmp_path)
    assert "bogus" in proc.stderr
