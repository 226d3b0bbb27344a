"""Fixtures shared by the tests of the ground side (operator commands, status, mission watch)."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from offboard.cli import build_parser


@pytest.fixture
def silent_url() -> Iterator[str]:
    """``udpout:`` to a bound UDP port on 127.0.0.1 where nobody answers."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield f"udpout:127.0.0.1:{sock.getsockname()[1]}"
    sock.close()


@pytest.fixture(scope="session")
def cli_imported() -> None:
    """Every ``offboard`` subcommand imported once (about 1.3 s), so that the timings of an
    in-process ``offboard.cli.main`` measure the command, not the imports."""
    build_parser()
