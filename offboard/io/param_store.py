"""Atomic persistence of the parameters set from a ground station (JSON).

The file sits in the daemon's state directory beside the mission store
(``mission.storage_path``'s directory, ``params.json``). It is written as the mission file is:
a temporary file, fsync, rename over the old one, fsync the directory, so a crash leaves the
old or the new file, never a torn one. It holds only the values a GCS set (by name), laid
over the config file at start (:func:`offboard.core.params.validate.overlay`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from offboard.config import Config
from offboard.errors import ParamStoreError
from offboard.io.atomic import write_text_atomically

FORMAT_VERSION = 1
FILE_NAME = "params.json"


@dataclass(frozen=True)
class Loaded:
    """What the file held.

    Attributes:
        values: the stored values by name (empty if none or unusable).
        problem: why the file is unusable (None: it was read, or there is none).
    """

    values: Mapping[str, Any] = field(default_factory=dict)
    problem: str | None = None


class ParamStore:
    """The parameter file at ``path``."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    @classmethod
    def for_config(cls, config: Config) -> ParamStore:
        """The store beside the mission file (``mission.storage_path``'s directory)."""
        return cls(Path(config.mission.storage_path).with_name(FILE_NAME))

    def load(self) -> Loaded:
        """The stored values; a missing file is none, a corrupt one a problem (never raised)."""
        if not self.path.exists():
            return Loaded()
        try:
            document = json.loads(self.path.read_text(encoding="utf-8"))
            if not isinstance(document, dict) or document.get("version") != FORMAT_VERSION:
                raise ValueError("not a version-1 parameter file")
            values = document.get("params")
            if not isinstance(values, dict) or not all(isinstance(k, str) for k in values):
                raise ValueError("no parameter mapping")
        except (OSError, ValueError) as err:
            return Loaded({}, f"{self.path}: unusable parameter file: {err}")
        return Loaded(values)

    def save(self, values: Mapping[str, float]) -> None:
        """Persist ``values`` atomically.

        Raises:
            ParamStoreError: the file could not be written; the old one is untouched.
        """
        text = json.dumps({"version": FORMAT_VERSION, "params": dict(values)}, indent=1)
        try:
            write_text_atomically(self.path, text)  # no temporary file left on failure
        except OSError as err:
            raise ParamStoreError(f"cannot store parameters in {self.path}: {err}") from err


__all__ = ["FILE_NAME", "FORMAT_VERSION", "Loaded", "ParamStore", "ParamStoreError"]
