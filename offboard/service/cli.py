"""``offboard service unit|install``: the systemd unit for this installation.

``offboard service unit`` prints the unit for the environment it runs from: ExecStart is the
absolute path of this environment's ``offboard`` script (``--prefix VENV``: that venv's).
``offboard service install`` writes it to ``ROOT/etc/systemd/system/offboard.service``,
the README (the unit's ``Documentation=``) to ``ROOT/usr/share/doc/offboard/README.md``
and, if there is none yet, the default config to ``ROOT/etc/offboard/offboard.yaml``;
then it prints the steps it leaves to the administrator (``useradd``, ``systemctl``).
``--dry-run`` prints what it would write and writes nothing; ``--root`` stages the files
under another directory (a package build, a test).
"""

from __future__ import annotations

import argparse
import os
import pwd
import sys
import sysconfig
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from offboard.config import default_config_path
from offboard.errors import ServiceError
from offboard.service.unit import (
    DEFAULT_CONFIG,
    DEFAULT_IP_ALLOW,
    DEFAULT_LOG_DIR,
    DEFAULT_USER,
    DOC_PATH,
    UnitSettings,
    render_unit,
)

UNIT_PATH = "/etc/systemd/system/offboard.service"


def script_path(prefix: str | None) -> str:
    """The absolute path of the ``offboard`` script of the venv ``prefix`` (default: the
    environment running this command).

    Raises:
        ServiceError: there is no executable ``offboard`` there.
    """
    scripts = Path(prefix) / "bin" if prefix else Path(sysconfig.get_path("scripts"))
    path = scripts.absolute() / "offboard"
    if not os.access(path, os.X_OK):
        raise ServiceError(f"no executable offboard script at {path} (--prefix: a venv)")
    return str(path)


def settings_from(args: argparse.Namespace) -> UnitSettings:
    """The unit's settings from the command line."""
    return UnitSettings(
        exec_path=script_path(args.prefix),
        user=args.user,
        config=args.config,
        log_dir=args.log_dir,
        ip_allow=tuple(args.ip_allow) if args.ip_allow else DEFAULT_IP_ALLOW,
    )


def readme_text() -> str:
    """The README of the installed package (its long description)."""
    try:
        payload = metadata.metadata("offboard").json.get("description")
    except metadata.PackageNotFoundError:
        payload = None
    if isinstance(payload, str) and payload.strip():
        return payload
    return "offboard: see `offboard --help` and `offboard run --help`.\n"


@dataclass(frozen=True)
class Planned:
    """A file ``install`` writes: where (under the root), its text, its mode, and whether an
    existing file is kept."""

    path: Path
    text: str
    mode: int
    keep_existing: bool = False


def plan(args: argparse.Namespace) -> list[Planned]:
    """The files ``install`` writes for ``args``."""
    root = Path(args.root)
    unit = render_unit(settings_from(args))
    config = default_config_path().read_text(encoding="utf-8")
    return [
        Planned(root / UNIT_PATH.lstrip("/"), unit, 0o644),
        Planned(root / DOC_PATH.lstrip("/"), readme_text(), 0o644),
        Planned(root / args.config.lstrip("/"), config, 0o640, keep_existing=True),
    ]


def next_steps(args: argparse.Namespace) -> list[str]:
    """The commands left to the administrator."""
    steps = []
    try:
        pwd.getpwnam(args.user)
    except KeyError:
        steps.append(
            f"useradd --system --home-dir /var/lib/offboard --shell /usr/sbin/nologin"
            f" --groups dialout {args.user}"
        )
    steps += [
        f"chgrp {args.user} {args.config}",
        "systemctl daemon-reload",
        "systemctl enable --now offboard",
    ]
    return steps


def unit_command(args: argparse.Namespace) -> int:
    """Print the unit."""
    sys.stdout.write(render_unit(settings_from(args)))
    return 0


def install_command(args: argparse.Namespace) -> int:
    """Write the unit, the README and the config (if absent); print the steps left."""
    for item in plan(args):
        if item.keep_existing and item.path.exists():
            print(f"kept {item.path} (exists)")
            continue
        if args.dry_run:
            print(f"would write {item.path} (mode {item.mode:04o}, {len(item.text)} bytes)")
            if item.path.name.endswith(".service"):
                sys.stdout.write(item.text)
            continue
        try:
            item.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = item.path.with_name(f".{item.path.name}.tmp")
            tmp.write_text(item.text, encoding="utf-8")
            tmp.chmod(item.mode)
            tmp.replace(item.path)
        except OSError as err:
            raise ServiceError(f"cannot write {item.path}: {err.strerror or err}") from err
        print(f"wrote {item.path}")
    print("then, as root:" if not args.dry_run else "and the steps left, as root:")
    for step in next_steps(args):
        print(f"  {step}")
    return 0


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--prefix", help="the venv whose bin/offboard runs (default: this environment)"
    )
    parser.add_argument("--user", default=DEFAULT_USER, help="the system user (default offboard)")
    parser.add_argument("--config", default=DEFAULT_CONFIG, help=f"default {DEFAULT_CONFIG}")
    parser.add_argument("--log-dir", default=DEFAULT_LOG_DIR, help=f"default {DEFAULT_LOG_DIR}")
    parser.add_argument(
        "--ip-allow",
        action="append",
        metavar="NET",
        help="an IPAddressAllow= entry (repeatable; replaces the default: "
        + " ".join(DEFAULT_IP_ALLOW)
        + ")",
    )


def register(subparsers: Any) -> None:
    """Add ``service`` to the ``offboard`` command line."""
    parser = subparsers.add_parser(
        "service", help="the systemd unit", description=__doc__.splitlines()[0]
    )
    sub = parser.add_subparsers(dest="service_command", required=True, metavar="ACTION")
    unit = sub.add_parser("unit", help="print the unit for this environment")
    _add_common(unit)
    unit.set_defaults(func=unit_command)
    install = sub.add_parser(
        "install", help="write the unit, the README and the config; print the steps left"
    )
    _add_common(install)
    install.add_argument("--root", default="/", help="write under this root (default /)")
    install.add_argument("--dry-run", action="store_true", help="write nothing; say what")
    install.set_defaults(func=install_command)


__all__ = ["UNIT_PATH", "plan", "register", "render_unit", "script_path"]
