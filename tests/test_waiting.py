"""Waiting for readable links, with and without busy polling (offboard.io.waiting)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import pytest

from offboard.io.waiting import wait_readable


@pytest.fixture
def pair() -> Iterator[tuple[socket.socket, socket.socket]]:
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    yield a, b
    a.close()
    b.close()


@pytest.mark.parametrize("busy_poll_s", [0.0, 0.5])
def test_a_waiting_datagram_is_readable_at_once(
    pair: tuple[socket.socket, socket.socket], busy_poll_s: float
) -> None:
    a, b = pair
    b.send(b"state")
    assert wait_readable([a.fileno()], 1.0, busy_poll_s) == [a.fileno()]


def test_a_datagram_arriving_while_polling_ends_the_wait(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    a, b = pair
    sent = threading.Event()

    def send_later() -> None:
        time.sleep(0.02)
        b.send(b"state")
        sent.set()

    sender = threading.Thread(target=send_later)
    start = time.monotonic()
    sender.start()
    readable = wait_readable([a.fileno()], 5.0, busy_poll_s=2.0)
    waited_s = time.monotonic() - start
    sender.join(5.0)
    assert sent.is_set()
    assert readable == [a.fileno()]
    assert waited_s < 1.0  # it returned on the datagram, not at the end of the poll


class StepClock:
    """A clock that advances ``step_s`` every time it is read (counts the reads)."""

    def __init__(self, step_s: float) -> None:
        self.now_s = 0.0
        self.reads = 0
        self.step_s = step_s

    def __call__(self) -> float:
        self.reads += 1
        self.now_s += self.step_s
        return self.now_s


def test_polling_lasts_busy_poll_s_then_the_rest_of_the_timeout_is_slept(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    a, _ = pair
    clock = StepClock(0.001)  # polls until 10 reads after the start
    start = time.monotonic()
    assert wait_readable([a.fileno()], 0.05, busy_poll_s=0.01, clock=clock) == []
    slept_s = time.monotonic() - start
    assert clock.reads == 11  # the start, then one per poll until 0.01 s had passed
    assert slept_s >= 0.035  # then select slept the other 0.04 s


def test_without_busy_polling_the_clock_is_never_read(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    a, _ = pair
    clock = StepClock(0.001)
    assert wait_readable([a.fileno()], 0.01, busy_poll_s=0.0, clock=clock) == []
    assert clock.reads == 0


def test_a_timeout_shorter_than_the_poll_is_all_polled(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    a, _ = pair
    clock = StepClock(0.001)
    assert wait_readable([a.fileno()], 0.005, busy_poll_s=1.0, clock=clock) == []
    assert clock.reads == 6  # polled 0.005 s and did not sleep after
