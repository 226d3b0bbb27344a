"""Atomic persistence of the accepted mission (JSON): write a temporary file, fsync it,
rename it over the old one, fsync the directory. A crash at any point leaves either the old
or the new file, never a torn one.

A failed write (ENOSPC, EFBIG, EIO) leaves no temporary file behind: the old file stays as
it was. A file found unusable at start (unreadable, corrupt, or no longer valid under the
current config) is kept aside under a timestamped name (``mission.json.corrupt-
20261217T062000Z``, ``mission.json.invalid-...``), so the next upload cannot overwrite it,
and reported (with ``faults``: one log line and a STATUSTEXT that every ground station gets
when it connects); the daemon starts with an empty mission. A progress sidecar that cannot
be written only loses the resume point (reported once, counted).

The file holds the raw items exactly as uploaded, so a restored mission downloads
bit-identically and gets the same ``opaque_id``. Floats are stored with ``repr`` precision
(NaN as the string ``"nan"``), which round-trips float32 values exactly.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

from offboard.config import Config
from offboard.core.mission.items import MISSION_ERROR, RawItem
from offboard.core.mission.persistence import MissionBuilder, Progress, Restored
from offboard.core.mission.validate import EMPTY_MISSION, Mission
from offboard.errors import MissionError
from offboard.io.atomic import write_text_atomically
from offboard.io.write_faults import WriteFaults, reason
from offboard.mavlink.messages.enums import MAV_SEVERITY_ERROR, MAV_SEVERITY_WARNING

FORMAT_VERSION = 1
_FLOAT_FIELDS = ("param1", "param2", "param3", "param4", "z")
_INT_FIELDS = tuple(f.name for f in fields(RawItem) if f.name not in _FLOAT_FIELDS)


def _encode_float(value: float) -> float | str:
    return "nan" if math.isnan(value) else value


def _item_to_json(item: RawItem) -> dict[str, Any]:
    data = asdict(item)
    for name in _FLOAT_FIELDS:
        data[name] = _encode_float(data[name])
    return data


def _item_from_json(data: Any, index: int) -> RawItem:
    if not isinstance(data, dict) or set(data) != set(_INT_FIELDS + _FLOAT_FIELDS):
        raise ValueError(f"item {index}: wrong fields")
    values: dict[str, Any] = {}
    for name in _INT_FIELDS:
        value = data[name]
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"item {index}: {name} is not an integer")
        values[name] = value
    for name in _FLOAT_FIELDS:
        value = data[name]
        if value == "nan":
            values[name] = math.nan
        elif isinstance(value, int | float) and not isinstance(value, bool):
            values[name] = float(value)
        else:
            raise ValueError(f"item {index}: {name} is not a number")
    return RawItem(**values)


class MissionStore:
    """The mission file at ``path``: a ``offboard.core.mission.persistence.MissionPersistence``."""

    def __init__(self, path: str | os.PathLike[str], faults: WriteFaults | None = None) -> None:
        self.path = Path(path)
        self._faults = faults

    @classmethod
    def for_config(
        cls,
        config: Config,
        path: str | os.PathLike[str] | None = None,
        faults: WriteFaults | None = None,
    ) -> MissionStore:
        """The store at ``path``, default ``config.mission.storage_path`` (``faults``: where
        its write faults and a mission file kept aside are reported)."""
        return cls(path if path is not None else config.mission.storage_path, faults)

    def save(self, mission: Mission) -> None:
        """Persist ``mission`` atomically (an empty mission is stored as an empty list).

        Raises:
            MissionError: the file could not be written (MAV_MISSION_ERROR); the old file,
                if any, is untouched.
        """
        document = {
            "version": FORMAT_VERSION,
            "opaque_id": mission.opaque_id,
            "items": [_item_to_json(item) for item in mission.raw],
        }
        text = json.dumps(document, indent=1)
        try:
            write_text_atomically(self.path, text)
        except OSError as err:
            if self._faults is not None:
                self._faults.count("mission_write_errors")
            raise MissionError(
                f"cannot store mission in {self.path}: {err}", result=MISSION_ERROR
            ) from err

    @property
    def progress_path(self) -> Path:
        """Where the progress is kept: beside the mission file."""
        return self.path.with_name(f"{self.path.name}.progress")

    def save_progress(self, progress: Progress) -> None:
        """Keep ``progress`` (written atomically; a failure only loses the resume point)."""
        text = json.dumps(
            {"opaque_id": progress.opaque_id, "seq": progress.seq, "active": progress.active}
        )
        try:
            write_text_atomically(self.progress_path, text, durable=False)
        except OSError as err:
            if self._faults is not None:
                self._faults.fault(
                    "mission_progress",
                    "mission_progress_write_errors",
                    MAV_SEVERITY_WARNING,
                    f"Mission progress not saved: {reason(err)}",
                    self.progress_path,
                    err,
                )

    def load_progress(self) -> Progress | None:
        """The progress kept, or None if there is none or it is unreadable."""
        try:
            data = json.loads(self.progress_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if not isinstance(data, dict):
            return None
        opaque_id, seq, active = data.get("opaque_id"), data.get("seq"), data.get("active")
        if not (isinstance(opaque_id, int) and isinstance(seq, int) and isinstance(active, bool)):
            return None
        return Progress(opaque_id, seq, active)

    def load(self, build: MissionBuilder) -> Restored:
        """Read the stored mission and re-validate it with ``build``.

        A missing file is an empty mission; an unreadable, corrupt or no longer valid one
        is reported in :attr:`Restored.problem` (never raised), and an empty mission used.
        """
        if not self.path.exists():
            return Restored(EMPTY_MISSION)
        try:
            document = json.loads(self.path.read_text(encoding="utf-8"))
            if not isinstance(document, dict) or document.get("version") != FORMAT_VERSION:
                raise ValueError("not a version-1 mission file")
            items = document.get("items")
            if not isinstance(items, list):
                raise ValueError("no item list")
            raw = [_item_from_json(data, index) for index, data in enumerate(items)]
        except (OSError, ValueError, TypeError) as err:
            kept = self._keep_aside("corrupt", f"unusable mission file: {err}")
            return Restored(EMPTY_MISSION, f"{self.path}: unusable mission file: {err}; {kept}")
        if not raw:
            return Restored(EMPTY_MISSION)
        try:
            return Restored(build(raw))
        except MissionError as err:
            kept = self._keep_aside("invalid", f"stored mission no longer valid: {err}")
            return Restored(
                EMPTY_MISSION, f"{self.path}: stored mission no longer valid: {err}; {kept}"
            )

    def _keep_aside(self, kind: str, problem: str) -> str:
        """Rename the unusable mission file to ``<name>.<kind>-<UTC stamp>`` and report it;
        what became of it, for the problem's text."""
        stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        aside = self.path.with_name(f"{self.path.name}.{kind}-{stamp}")
        n = 0
        while aside.exists():
            n += 1
            aside = self.path.with_name(f"{self.path.name}.{kind}-{stamp}-{n}")
        try:
            os.rename(self.path, aside)
        except OSError as err:
            kept = f"could not be kept aside ({err.strerror or err})"
            text = f"Mission file {kind}, not kept aside; mission empty"
        else:
            kept = f"kept as {aside}"
            text = f"Mission file {kind}: kept aside; mission empty"
        if self._faults is not None:
            self._faults.fault(
                "mission_file", f"mission_file_{kind}", MAV_SEVERITY_ERROR, text, aside, problem
            )
        return kept


__all__ = ["FORMAT_VERSION", "MissionStore", "Restored"]
