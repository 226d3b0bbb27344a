"""Build a new flight controller off the tick path (a worker thread) for the loop to swap in.

Building the MPC's condensed matrices takes tens of milliseconds at the flight profile's
N = 90 (about a whole 50 ms period) and grows with N: the loop must never wait for it. A
:class:`ControllerBuilder` runs ``build(config)`` on a daemon thread; the loop asks
:meth:`ControllerBuilder.take` between ticks and swaps the result in only while it is not
commanding (:mod:`offboard.daemon.params`), so a controller is never changed under a flight.
A request made while a build runs is built after it (the latest config wins); numpy's
matrix work releases the GIL, and the thread holds it at most one switch interval (5 ms) at
a time otherwise.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from offboard.config import Config
from offboard.core.control.flight import FlightController
from offboard.errors import OffboardError

_LOG = logging.getLogger("offboard.daemon.rebuild")

BuildController = Callable[[Config], FlightController]


@dataclass(frozen=True)
class Built:
    """A finished build.

    Attributes:
        config: the config it was built from.
        controller: the controller, or None if the build failed.
        error: why it failed ("" if it did not).
    """

    config: Config
    controller: FlightController | None
    error: str = ""


class ControllerBuilder:
    """One build at a time on a worker thread; the newest request wins.

    Args:
        build: makes the flight controller of a config (``make_flight_controller``).
    """

    def __init__(self, build: BuildController) -> None:
        self._build = build
        self._lock = threading.Lock()
        self._wanted: Config | None = None
        self._done: Built | None = None
        self._thread: threading.Thread | None = None

    @property
    def busy(self) -> bool:
        """A build is running or waiting, or a result waits to be taken."""
        with self._lock:
            return self._thread is not None or self._wanted is not None or self._done is not None

    def request(self, config: Config) -> None:
        """Build ``config``'s controller (after the build running now, if any); returns at once."""
        with self._lock:
            self._wanted = config
            self._done = None
            if self._thread is None:
                self._start_locked()

    def _start_locked(self) -> None:
        config, self._wanted = self._wanted, None
        if config is None:
            self._thread = None
            return
        self._thread = threading.Thread(
            target=self._run, args=(config,), name="controller-build", daemon=True
        )
        self._thread.start()

    def _run(self, config: Config) -> None:
        try:
            built = Built(config, self._build(config))
        except (OffboardError, ValueError, ArithmeticError, np.linalg.LinAlgError) as err:
            _LOG.error("controller build failed", extra={"fields": {"error": str(err)}})
            built = Built(config, None, str(err))
        with self._lock:
            if self._wanted is None:
                self._done = built
            self._start_locked()

    def take(self) -> Built | None:
        """The finished build of the latest request, once (None: none finished yet)."""
        with self._lock:
            done, self._done = self._done, None
            return done

    def join(self, timeout_s: float) -> None:
        """Wait for the running build (tests and shutdown), at most ``timeout_s``."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout_s)


__all__ = ["BuildController", "Built", "ControllerBuilder"]
