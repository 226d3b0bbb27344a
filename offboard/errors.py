"""The project's one exception hierarchy.

Every error raised on purpose by ``offboard`` or ``sim`` derives from :class:`OffboardError`;
third-party errors are wrapped with ``raise ... from err`` at the boundary where they occur.
"""

from __future__ import annotations

from typing import Any


class OffboardError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(OffboardError):
    """A configuration file or value is invalid.

    Attributes:
        path: the file the value came from, or ``None`` for values built in code.
        key: dotted key of the offending value (e.g. ``mpc.prediction_horizon``).
    """

    def __init__(self, message: str, *, path: str | None = None, key: str | None = None):
        self.path = path
        self.key = key
        where = ", ".join(part for part in (path, f"key '{key}'" if key else None) if part)
        super().__init__(f"{where}: {message}" if where else message)


class SolverError(OffboardError):
    """A QP solve failed or returned a solution that did not pass its checks.

    Attributes:
        reason: short machine-readable cause (``infeasible``, ``not_finite``, ...).
        problem: the failed problem data, kept for post-mortem analysis.
    """

    def __init__(self, reason: str, message: str, problem: Any = None):
        self.reason = reason
        self.problem = problem
        super().__init__(f"{reason}: {message}")


class InfeasibleError(SolverError):
    """The QP has no point that satisfies its (hard) constraints."""

    def __init__(self, message: str, problem: Any = None):
        super().__init__("infeasible", message, problem)


class LinkError(OffboardError):
    """A MAVLink endpoint could not be opened, or a message could not be decoded."""


class MessageError(LinkError):
    """A decoded MAVLink message carried invalid fields (non-finite, out of range)."""


class MissionError(OffboardError):
    """A mission item or transfer was rejected.

    Attributes:
        result: the MAV_MISSION_RESULT code that tells the peer why.
        seq: the index of the offending item, when one is to blame.
    """

    def __init__(self, message: str, *, result: int, seq: int | None = None):
        self.result = result
        self.seq = seq
        prefix = f"item {seq}: " if seq is not None else ""
        super().__init__(f"{prefix}{message}")


class ParamStoreError(OffboardError):
    """The daemon's parameter file could not be written (the values stay in force)."""


class ServiceError(OffboardError):
    """The systemd service cannot be installed as asked (a bad path, a file not writable)."""
