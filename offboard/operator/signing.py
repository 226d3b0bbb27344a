"""MAVLink 2 signing on the ground side: ``offboard signing keygen`` and ``--signing-key``.

``offboard signing keygen PATH`` writes a new key file (64 hex characters, mode 0600,
atomically): 32 random bytes, or with ``--passphrase`` the SHA-256 of a passphrase read from
the terminal (twice) or from standard input, which is the key MAVProxy's ``signing setup
PASSPHRASE`` and QGroundControl derive from the same passphrase. It refuses to replace an
existing file unless ``--force``, and prints the key's fingerprint (the first 8 bytes of the
SHA-256 of the key, never the key), to compare the copies on the vehicle and the ground.

``--signing-key FILE`` (every command that talks to the daemon) signs with that key.
"""

from __future__ import annotations

import argparse
import getpass
import hashlib
import secrets
import sys
from pathlib import Path
from typing import Any

from offboard.cliutil import EXIT_OK
from offboard.errors import ConfigError
from offboard.io.signing_store import client_signing, write_key
from offboard.mavlink.signing import KEY_BYTES, LinkSigning, key_from_passphrase


def add_signing_option(parser: argparse.ArgumentParser) -> None:
    """``--signing-key FILE``."""
    parser.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help="sign with the MAVLink 2 key in FILE (the daemon's link.gcs_signing key; mode"
        " 0600) and take only signed replies; default: unsigned",
    )


def signing_option(key_file: Path | None) -> LinkSigning | None:
    """The signing of ``--signing-key`` (None: not given).

    Raises:
        ConfigError: the key file is refused (missing, readable by others, not a key).
    """
    return None if key_file is None else client_signing(key_file)


def fingerprint(key: bytes) -> str:
    """A key's fingerprint: the first 8 bytes of its SHA-256, hex (safe to show)."""
    return hashlib.sha256(key).hexdigest()[:16]


def _passphrase() -> str:
    """A passphrase from the terminal (asked twice) or the first line of standard input."""
    if sys.stdin.isatty():
        first = getpass.getpass("passphrase: ")
        if getpass.getpass("again: ") != first:
            raise ConfigError("the passphrases differ", key="--passphrase")
    else:
        first = sys.stdin.readline().rstrip("\r\n")
    if len(first) < 8:
        raise ConfigError("a passphrase has at least 8 characters", key="--passphrase")
    return first


def keygen(args: argparse.Namespace) -> int:
    """``offboard signing keygen PATH``: write a new key file."""
    path: Path = args.path
    if path.exists() and not args.force:
        raise ConfigError(f"{path} exists (--force replaces it)", key="PATH")
    key = key_from_passphrase(_passphrase()) if args.passphrase else secrets.token_bytes(KEY_BYTES)
    try:
        write_key(path, key)
    except OSError as err:
        raise ConfigError(f"cannot write {path}: {err.strerror or err}", key="PATH") from err
    print(f"wrote {path} (mode 0600), key fingerprint {fingerprint(key)}")
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add ``offboard signing keygen``."""
    parser = subparsers.add_parser(
        "signing",
        help="MAVLink 2 signing keys",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="signing_command", required=True, metavar="ACTION")
    p = sub.add_parser("keygen", help="write a new key file (64 hex characters, mode 0600)")
    p.add_argument("path", type=Path, metavar="PATH", help="the key file to write")
    p.add_argument(
        "--passphrase",
        action="store_true",
        help="derive the key from a passphrase (SHA-256, as MAVProxy and QGroundControl do),"
        " read from the terminal or standard input",
    )
    p.add_argument("--force", action="store_true", help="replace an existing file")
    p.set_defaults(func=keygen)


__all__ = ["add_signing_option", "fingerprint", "keygen", "register", "signing_option"]
