"""A one-shot timer with a descriptor ``select`` can wait on (Linux ``timerfd``).

A stream endpoint that is down has no socket or device to offer the daemon's ``select`` loop;
it offers this timer instead, armed for its next reconnection attempt, so the loop wakes when
the attempt is due without polling and without a thread. Python has ``os.timerfd_create`` from
3.13; before that the same two libc calls are made through :mod:`ctypes`.
"""

from __future__ import annotations

import contextlib
import ctypes
import os

from offboard.errors import LinkError

_CLOCK_MONOTONIC = 1
_TFD_NONBLOCK = os.O_NONBLOCK
_TFD_CLOEXEC = os.O_CLOEXEC


class _Timespec(ctypes.Structure):
    _fields_ = (("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long))


class _Itimerspec(ctypes.Structure):
    _fields_ = (("it_interval", _Timespec), ("it_value", _Timespec))


class RetryTimer:
    """A non-blocking one-shot timer on ``CLOCK_MONOTONIC``; readable once it has expired.

    Raises:
        LinkError: the system has no timerfd (not Linux).
    """

    def __init__(self) -> None:
        try:
            self._libc = ctypes.CDLL(None, use_errno=True)
            create = self._libc.timerfd_create
        except (OSError, AttributeError) as err:
            raise LinkError(f"no timerfd on this system: {err}") from err
        fd = int(create(_CLOCK_MONOTONIC, _TFD_NONBLOCK | _TFD_CLOEXEC))
        if fd < 0:
            code = ctypes.get_errno()
            raise LinkError(f"timerfd_create failed: {os.strerror(code)}")
        self._fd = fd

    def fileno(self) -> int:
        """The timer's descriptor (readable from expiry until :meth:`clear`)."""
        return self._fd

    def arm(self, delay_s: float) -> None:
        """Expire ``delay_s`` from now (replacing any earlier setting), s."""
        self._set(max(delay_s, 1e-6))

    def clear(self) -> None:
        """Disarm, and consume an expiry (the descriptor is no longer readable)."""
        self._set(0.0)
        with contextlib.suppress(BlockingIOError):  # not expired: nothing to consume
            os.read(self._fd, 8)

    def _set(self, delay_s: float) -> None:
        sec = int(delay_s)
        spec = _Itimerspec(_Timespec(0, 0), _Timespec(sec, int((delay_s - sec) * 1e9)))
        if self._libc.timerfd_settime(self._fd, 0, ctypes.byref(spec), None) != 0:
            raise LinkError(f"timerfd_settime failed: {os.strerror(ctypes.get_errno())}")

    def close(self) -> None:
        """Close the descriptor."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


__all__ = ["RetryTimer"]
