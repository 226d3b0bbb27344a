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
    write_bytes_atomically(path, text.encode("utf-8"), durable)


def write_bytes_atomically(
    path: Path, data: bytes, durable: bool = True, mode: int | None = None
) -> None:
    """Replace ``path``'s content with ``data``, atomically (see :func:`write_text_atomically`).

    Args:
        mode: the file's permission bits (e.g. 0o600 for a key), set on the temporary file
            from its creation, before anything is written to it; None: the umask's default.

    Raises:
        OSError: the write failed; ``path`` is untouched and no temporary file is left.
    """
    tmp = temporary_path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
        fd = os.open(tmp, flags, 0o666 if mode is None else mode)
        with open(fd, "wb") as handle:
            if mode is not None:
                os.fchmod(handle.fileno(), mode)  # an older temporary file kept its mode
            handle.write(data)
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


__all__ = ["temporary_path", "write_bytes_atomically", "write_text_atomically"]
