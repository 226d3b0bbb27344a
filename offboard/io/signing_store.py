"""The signing key file and the persisted signing timestamps.

Key file (``key_file`` of ``link.gcs_signing`` / ``link.vehicle_signing``): 64 hexadecimal
characters (the 32-byte key; surrounding white space ignored), as ``offboard signing keygen``
writes it, or exactly 32 raw bytes. It must be a regular file owned by the user the daemon runs
as and not readable or writable by group or others (mode 0600 or 0400): anything else is
refused at start with a :class:`~offboard.errors.ConfigError` naming the key and the path. A
new key (SETUP_SIGNING, ``keygen``) is written atomically with mode 0600.

Timestamp file (``timestamp_file``, by default ``signing-gcs.json`` / ``signing-vehicle.json``
beside the mission file): JSON ``{"timestamp": N, "streams": [[link_id, sysid, compid, N],
...]}``, our last signing timestamp and each peer stream's last accepted one. The daemon saves
it every :data:`SAVE_PERIOD_S` when it changed (a cheap write: no fsync) and at exit
(durable), so a frame recorded before a restart is refused after it, and our timestamp
resumes ahead of the saved one. A frame accepted in the last seconds before a crash (not a
clean stop) is newer than the saved stream timestamp and could be replayed once.
"""

from __future__ import annotations

import json
import logging
import os
import stat
from dataclasses import dataclass
from pathlib import Path

from offboard.errors import ConfigError
from offboard.io.atomic import write_bytes_atomically
from offboard.mavlink.signing import (
    ALLOWABLE_UNSIGNED,
    DEFAULT_ALLOW_UNSIGNED,
    KEY_BYTES,
    MAX_TIMESTAMP,
    LinkSigning,
    SigningState,
    StreamKey,
)

SAVE_PERIOD_S = 2.0
"""A changed signing state is saved this often (monotonic s)."""
KEY_MODE = 0o600
"""The mode a key file is written with."""

_LOG = logging.getLogger("offboard.io.signing_store")


def read_key(path: Path, key_name: str) -> bytes:
    """The 32-byte key in ``path``, after checking who may read it.

    Args:
        path: the key file.
        key_name: the config key naming it (e.g. ``link.gcs_signing.key_file``), for errors.

    Raises:
        ConfigError: the file is missing, not a regular file, not ours, readable or writable
            by group or others, or holds neither 64 hex characters nor 32 bytes.
    """
    try:
        info = os.stat(path)
    except OSError as err:
        raise ConfigError(f"cannot read the key {path}: {err.strerror}", key=key_name) from err
    if not stat.S_ISREG(info.st_mode):
        raise ConfigError(f"the key {path} is not a regular file", key=key_name)
    if info.st_uid != os.geteuid():
        raise ConfigError(
            f"the key {path} is owned by uid {info.st_uid}, not by this user ({os.geteuid()})",
            key=key_name,
        )
    if info.st_mode & 0o077:
        raise ConfigError(
            f"the key {path} has mode {stat.S_IMODE(info.st_mode):04o}: group or others may "
            f"read or write it (chmod 600 {path})",
            key=key_name,
        )
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ConfigError(f"cannot read the key {path}: {err.strerror}", key=key_name) from err
    key = parse_key(data)
    if key is None:
        raise ConfigError(
            f"the key {path} holds neither {2 * KEY_BYTES} hex characters nor {KEY_BYTES} bytes",
            key=key_name,
        )
    return key


def parse_key(data: bytes) -> bytes | None:
    """A key file's content as the key (None: not a key)."""
    text = data.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(data) == KEY_BYTES:
        return bytes(data)
    return None


def write_key(path: Path, key: bytes) -> None:
    """Write ``key`` to ``path`` as 64 hex characters, atomically, mode 0600.

    Raises:
        OSError: the file could not be written (the old one is untouched).
        ValueError: ``key`` is not 32 bytes.
    """
    if len(key) != KEY_BYTES:
        raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
    write_bytes_atomically(path, (key.hex() + "\n").encode("ascii"), mode=KEY_MODE)


def read_state(path: Path) -> SigningState | None:
    """The persisted signing state (None: no file yet).

    Raises:
        ConfigError: the file exists but cannot be read or is not a signing state (the
            replay protection it carries must not be dropped silently: remove it by hand).
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as err:
        raise ConfigError(f"cannot read the signing timestamps {path}: {err.strerror}") from err
    try:
        data = json.loads(text)
        timestamp = _stamp(data["timestamp"])
        streams: dict[StreamKey, int] = {}
        for entry in data["streams"]:
            link_id, system_id, component_id, stamp = (int(v) for v in entry)
            if not all(0 <= v <= 255 for v in (link_id, system_id, component_id)):
                raise ValueError(f"bad stream {entry!r}")
            streams[(link_id, system_id, component_id)] = _stamp(stamp)
    except (ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"the signing timestamps {path} are not valid: {err}") from err
    return SigningState(timestamp, streams)


def _stamp(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_TIMESTAMP:
        raise ValueError(f"bad timestamp {value!r}")
    return value


def write_state(path: Path, state: SigningState, durable: bool) -> None:
    """Save ``state`` atomically (``durable``: fsynced, at exit).

    Raises:
        OSError: the write failed (the previous file is untouched).
    """
    streams = [[*key, stamp] for key, stamp in sorted(state.streams.items())]
    text = json.dumps({"timestamp": state.timestamp, "streams": streams}) + "\n"
    write_bytes_atomically(path, text.encode("utf-8"), durable=durable, mode=KEY_MODE)


def client_signing(key_file: Path, key_name: str = "--signing-key") -> LinkSigning:
    """Signing for a ground-side command (``offboard mission``, ``arm`` ...): the key from
    ``key_file`` (checked as the daemon checks it), timestamps from the wall clock (nothing
    persisted: each run starts newer than the last), RADIO_STATUS also accepted unsigned,
    and a link id of its own per process (two commands running at once are two signing
    streams, neither refused as the other's replay).

    Raises:
        ConfigError: the key file is refused.
    """
    key = read_key(key_file, key_name)
    allowed = [ALLOWABLE_UNSIGNED[n] for n in DEFAULT_ALLOW_UNSIGNED]
    return LinkSigning(key, os.getpid() & 0xFF, allowed)


@dataclass
class SavedSigning:
    """One link's signing state and where it is saved.

    Attributes:
        name: ``gcs`` or ``vehicle``.
        signing: the state the endpoint uses.
        key_path: the key file (SETUP_SIGNING replaces it).
        state_path: the timestamp file.
        save_errors: saves that failed (logged; the state stays in memory).
    """

    name: str
    signing: LinkSigning
    key_path: Path
    state_path: Path
    save_errors: int = 0
    _next_save_s: float = 0.0

    @classmethod
    def open(
        cls,
        name: str,
        key_file: str,
        allow_unsigned: tuple[str, ...],
        link_id: int,
        state_path: Path,
        key_name: str,
    ) -> SavedSigning:
        """Read the key (checked) and the saved timestamps, and build the link's state.

        Raises:
            ConfigError: the key file or the timestamp file is refused (see above).
        """
        key_path = Path(key_file)
        key = read_key(key_path, key_name)
        state = read_state(state_path)
        ids = [ALLOWABLE_UNSIGNED[n] for n in allow_unsigned]
        signing = LinkSigning(key, link_id, ids, state)
        return cls(name, signing, key_path, state_path)

    def poll(self, now_s: float) -> None:
        """Save the state if it changed and the period is up (``now_s``: monotonic s)."""
        if now_s < self._next_save_s or not self.signing.changed:
            return
        self._next_save_s = now_s + SAVE_PERIOD_S
        self.save(durable=False)

    def save(self, durable: bool = True) -> bool:
        """Save the state now; False (logged, counted) if the write failed."""
        try:
            write_state(self.state_path, self.signing.state(), durable)
        except OSError as err:
            self.save_errors += 1
            self.signing.changed = True
            _LOG.warning(
                "signing timestamps not saved",
                extra={
                    "fields": {"link": self.name, "path": str(self.state_path), "error": str(err)}
                },
            )
            return False
        return True


__all__ = [
    "KEY_MODE",
    "SAVE_PERIOD_S",
    "SavedSigning",
    "client_signing",
    "parse_key",
    "read_key",
    "read_state",
    "write_key",
    "write_state",
]
