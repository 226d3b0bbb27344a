"""Files replaced atomically: a reader sees the old content or the new, never a torn one.

The text goes to a temporary file beside the target (``.NAME.tmp``), is flushed (and, when
``durable``, fsynced with its directory after the rename, so that a power cut keeps one of the
two), and replaces the target with ``os.replace``. A failed write removes the temporary file
and leaves the target as it was.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path


def temporary_path(path: Path) -> Path:
    """Where :func:`write_text_atomically` writes before the rename."""
    return path.with_name(f".{path.name}.tmp")


def write_text_atomically(path: Path, text: str, durable: bool = True) -> None:
    """Replace ``path``'s content with ``text`` (UTF-8), atomically.

    Args:
        path: the file to replace (its directory is created if missing).
        text: the new content.
        durable: fsync the file and, after the rename, its directory (False: a cheap write
            for state that may be lost, e.g. a resume point written while flying).

    Raises:
        OSError: the write failed; ``path`` is untouched and no temporary file is left.
    """
    tmp = temporary_path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            if durable:
                os.fsync(handle.fileno())
        os.replace(tmp, path)
        if durable:
            directory = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(directory)
            finally:
                os.close(directory)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


__all__ = ["temporary_path", "write_text_atomically"]
