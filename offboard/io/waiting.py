"""Waiting for readable descriptors, with optional busy polling first.

A process that sleeps in ``select`` pays for its wake-up when a datagram arrives: the CPU
leaves its idle state (a deep C-state on a board; a halted vCPU the hypervisor descheduled
in a virtual machine), and the code and data of the latency path come back cold. On this
project's 2-vCPU build host that doubled the daemon's state-in to command-out time whenever
it slept a few milliseconds between states (``offboard bench loop``: against the PX4 and
ArduPilot personalities, whose emulated rate loop keeps the daemon waiting longest).

:func:`wait_readable` polls the descriptors without sleeping for up to ``busy_poll_s``
before it blocks for the rest of the timeout: the user-space form of Linux's
``net.core.busy_poll``. The price is one core kept busy while it polls; give the daemon a
core of its own (systemd ``CPUAffinity=``) where that matters.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable, Sequence


def wait_readable(
    fds: Sequence[int],
    timeout_s: float,
    busy_poll_s: float = 0.0,
    clock: Callable[[], float] = time.monotonic,
) -> list[int]:
    """The descriptors of ``fds`` that are readable within ``timeout_s`` (s, >= 0; empty
    when none became readable in time).

    With ``busy_poll_s`` > 0 (s) the first ``min(busy_poll_s, timeout_s)`` are spent polling
    (``select`` with a zero timeout, ``clock`` monotonic seconds), the rest blocked in
    ``select``; with 0 it blocks at once.
    """
    if busy_poll_s > 0.0:
        spin_s = min(busy_poll_s, timeout_s)
        start_s = clock()
        while True:
            readable, _, _ = select.select(fds, [], [], 0.0)
            if readable:
                return readable
            if clock() - start_s >= spin_s:
                break
        timeout_s = max(0.0, timeout_s - spin_s)
        if timeout_s == 0.0:
            return []
    readable, _, _ = select.select(fds, [], [], timeout_s)
    return readable


__all__ = ["wait_readable"]
