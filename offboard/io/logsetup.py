"""Logging for the daemon and the tools: JSON lines or key=value text on stderr.

A log call carries its structured fields in the ``fields`` extra, named and not numbered
(MAV_CMD and MAV_RESULT names from :mod:`offboard.mavlink.messages.enums`, session and
verdict names as they are spelled in the code)::

    _LOG.info("command ack", extra=log_fields(command=command_name(c), result=...))

Both formats keep every field:

* ``json`` (the service's default, one object per line for the journal):
  ``{"time": 1765.123456, "level": "info", "logger": "offboard.daemon.loop",
  "msg": "transition", "kind": "verdict", ...}``; strict JSON (RFC 8259): a NaN or an
  infinity, which it has no number for, is written as the string ``"nan"`` / ``"inf"``.
* ``text`` (for a terminal): ``TIME LEVEL logger msg key=value key=value``, TIME in UTC ISO
  8601 with milliseconds, LEVEL upper case; a value that is empty or holds a space, a quote,
  an ``=`` or a control character is written as a JSON string (double quotes, backslash
  escapes), None as ``null``, booleans as ``true``/``false``, lists and dicts as compact JSON;
  a traceback follows on the next lines.
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import math
import sys
from typing import Any

from offboard.errors import OffboardError

FORMATS = ("json", "text")
"""The ``--log-format`` choices."""


LEVELS = ("debug", "info", "warning", "error", "critical")
"""The ``--log-level`` names (any case)."""


class LogSetupError(OffboardError):
    """An unknown log level or format was asked for."""


def log_fields(**fields: Any) -> dict[str, dict[str, Any]]:
    """The ``extra`` of a log call that carries ``fields`` (both formatters print them)."""
    return {"fields": fields}


def _record_fields(record: logging.LogRecord) -> dict[str, Any]:
    fields = getattr(record, "fields", None)
    return fields if isinstance(fields, dict) else {}


class JsonFormatter(logging.Formatter):
    """One JSON object per record: time, level, logger, message and the ``fields`` extra."""

    def format(self, record: logging.LogRecord) -> str:
        """The record as a JSON line."""
        data: dict[str, Any] = {
            "time": round(record.created, 6),
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
        }
        data.update(_record_fields(record))
        if record.exc_info:
            data["exc"] = self.formatException(record.exc_info)
        try:
            return json.dumps(data, default=str, allow_nan=False)
        except ValueError:  # NaN or an infinity (a refused value): strict JSON has no such number
            return json.dumps(_strict(data), default=str)


def _strict(value: Any) -> Any:
    """``value`` with every non-finite float written as the string JSON lacks a number for
    (``"nan"``, ``"inf"``, ``"-inf"``), inside lists, tuples and dicts too."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, dict):
        return {key: _strict(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(item) for item in value]
    return value


def text_value(value: Any) -> str:
    """One field value as the text format writes it (see the module docstring)."""
    if isinstance(value, str):
        value = str.__str__(value)  # a str enum's value, as json.dumps writes it
        plain = value != "" and not any(
            c.isspace() or c in '"=\\' or not c.isprintable() for c in value
        )
        return value if plain else json.dumps(value, ensure_ascii=False)
    if value is None or isinstance(value, bool | int | float | list | tuple | dict):
        try:
            text = json.dumps(value, default=str, ensure_ascii=False, separators=(",", ":"))
        except ValueError:  # a circular container
            text = repr(value)
        return text if " " not in text else json.dumps(text, ensure_ascii=False)
    return text_value(str(value))


class TextFormatter(logging.Formatter):
    """``TIME LEVEL logger msg key=value ...``: the fields kept, readable in a terminal."""

    def format(self, record: logging.LogRecord) -> str:
        """The record as one line (and its traceback, if any, on the lines after)."""
        stamp = dt.datetime.fromtimestamp(record.created, dt.timezone.utc)
        parts = [
            stamp.strftime("%Y-%m-%dT%H:%M:%S.") + f"{stamp.microsecond // 1000:03d}Z",
            record.levelname,
            record.name,
            record.getMessage(),
        ]
        parts.extend(f"{key}={text_value(value)}" for key, value in _record_fields(record).items())
        line = " ".join(parts)
        if record.exc_info:
            line += "\n" + self.formatException(record.exc_info)
        return line


def setup_logging(level: str, fmt: str) -> None:
    """Configure the root logger: JSON lines (``json``) or key=value text (``text``) on stderr.

    Args:
        level: one of :data:`LEVELS` (any case).
        fmt: one of :data:`FORMATS`.

    Raises:
        LogSetupError: an unknown level or format (nothing is changed).
    """
    if level.lower() not in LEVELS:
        raise LogSetupError(f"log level {level!r}: expected one of {', '.join(LEVELS)}")
    if fmt not in FORMATS:
        raise LogSetupError(f"log format {fmt!r}: expected one of {', '.join(FORMATS)}")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter() if fmt == "json" else TextFormatter())
    root = logging.getLogger()
    root.setLevel(level.upper())
    root.handlers[:] = [handler]


__all__ = [
    "FORMATS",
    "LEVELS",
    "JsonFormatter",
    "LogSetupError",
    "TextFormatter",
    "log_fields",
    "setup_logging",
    "text_value",
]
