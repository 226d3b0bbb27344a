"""The systemd unit of the daemon, rendered for an installation (``offboard service unit``).

One template, so the shipped ``config/offboard.service`` (rendered for the documented
install: a venv in ``/opt/offboard``, user ``offboard``) and the unit ``offboard service
install`` writes for the current environment cannot drift apart (a test compares them).

The hardening (``systemd-analyze security`` exposure 1.4 for the shipped unit) allows what
the daemon needs and nothing else:

* no capabilities at all (UDP and TCP ports above 1024; a serial autopilot through the
  ``dialout`` group: ``SupplementaryGroups=dialout``);
* devices: ``PrivateDevices=no`` so that serial devices stay visible, with
  ``DevicePolicy=closed`` (the pseudo devices /dev/null, /dev/zero, /dev/urandom, ...) and
  ``DeviceAllow=`` read-write for the serial groups ``char-ttyS`` (on-board UARTs),
  ``char-ttyUSB`` (FTDI, CP210x), ``char-ttyACM`` (USB CDC: a flight controller's own USB)
  and ``char-ttyAMA`` (the Raspberry Pi's UART);
* the network: AF_UNIX (the notify socket, the journal), AF_INET, AF_INET6; ``IPAddressDeny=
  any`` with ``IPAddressAllow=`` localhost, link-local and the private ranges by default
  (``--ip-allow`` replaces them; a drop-in ``IPAddressAllow=`` adds to them);
* files: the whole file system read-only (``ProtectSystem=strict``) but the state, logs and
  configuration directories; ``/home``, ``/root`` and ``/run/user`` hidden
  (``ProtectHome=yes``), or read-only when the venv lives there;
* ``MemoryDenyWriteExecute=yes`` (numpy, scipy, DAQP and OSQP map no writable code; a test
  starts the daemon under the kernel's equivalent, PR_SET_MDWE), ``RestrictRealtime=yes``
  (the daemon asks for no realtime priority; ``Nice=-5`` is set by systemd before it drops
  its privileges), ``SystemCallFilter=@system-service`` less ``@privileged @resources``,
  denied calls failing with EPERM rather than killing the daemon mid-flight.
"""

from __future__ import annotations

import ipaddress
import re
from dataclasses import dataclass, field
from pathlib import PurePosixPath

from offboard.errors import ServiceError

DEFAULT_PREFIX = "/opt/offboard"
"""The documented install's venv."""
DEFAULT_USER = "offboard"
DEFAULT_CONFIG = "/etc/offboard/offboard.yaml"
DEFAULT_LOG_DIR = "/var/log/offboard"
DOC_PATH = "/usr/share/doc/offboard/README.md"
"""Where ``offboard service install`` puts the README (the unit's ``Documentation=``)."""
DEFAULT_IP_ALLOW = ("localhost", "link-local", "10.0.0.0/8", "172.16.0.0/12", "192.168.0.0/16")
"""Where the vehicle and the ground stations may be: this host, link-local, private nets."""
_SPECIAL_IP = frozenset(("any", "localhost", "link-local", "multicast"))
_HOME_DIRS = ("/home", "/root", "/run/user")
_USER_NAME = re.compile(r"[a-z_][a-z0-9_-]{0,31}")

TEMPLATE = """\
# The offboard MPC daemon on the companion computer; `offboard service unit` prints this
# unit for another installation, `offboard service install` writes it (README, "Deploying
# as a service": the install steps, what the hardening allows and how to widen it).
#
# The daemon speaks the notify protocol itself: READY=1 once the vehicle link is up, then
# WATCHDOG=1 from the 20 Hz control tick, so a stuck loop stops the pings and systemd
# restarts it. The vehicle's own command-loss failsafe covers the restart gap.
[Unit]
Description=Offboard MPC controller (MAVLink companion computer)
Documentation=file://{doc_path}
After=network-online.target
Wants=network-online.target
StartLimitIntervalSec=60
StartLimitBurst=5

[Service]
Type=notify
NotifyAccess=main
ExecStart={exec_start} run --config {config} --log-dir {log_dir}
Restart=on-failure
RestartSec=1
WatchdogSec=2
# Start-up lasts until the vehicle's first HEARTBEAT (READY=1): the autopilot may boot later.
TimeoutStartSec=infinity
TimeoutStopSec=5
KillSignal=SIGTERM
User={user}
Group={user}
# Serial autopilots (/dev/ttyUSB0, /dev/ttyACM0, ...) belong to the dialout group.
SupplementaryGroups=dialout
ConfigurationDirectory=offboard
ConfigurationDirectoryMode=0750
LogsDirectory=offboard
LogsDirectoryMode=0750
StateDirectory=offboard
StateDirectoryMode=0750
UMask=0027
Nice=-5

# Hardening (systemd-analyze security: exposure <= 2.5).
CapabilityBoundingSet=
AmbientCapabilities=
NoNewPrivileges=yes
ProtectSystem=strict
ProtectHome={protect_home}
PrivateTmp=yes
PrivateMounts=yes
# Serial devices must stay visible: no PrivateDevices, but a closed device policy.
PrivateDevices=no
DevicePolicy=closed
DeviceAllow=char-ttyS rw
DeviceAllow=char-ttyUSB rw
DeviceAllow=char-ttyACM rw
DeviceAllow=char-ttyAMA rw
ProtectKernelTunables=yes
ProtectKernelModules=yes
ProtectKernelLogs=yes
ProtectControlGroups=yes
ProtectClock=yes
ProtectHostname=yes
ProtectProc=invisible
ProcSubset=pid
RestrictNamespaces=yes
RestrictRealtime=yes
RestrictSUIDSGID=yes
LockPersonality=yes
MemoryDenyWriteExecute=yes
RemoveIPC=yes
SystemCallFilter=@system-service
SystemCallFilter=~@privileged @resources
SystemCallErrorNumber=EPERM
SystemCallArchitectures=native
RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6
# The vehicle's and the ground stations' networks; a drop-in (systemctl edit offboard)
# adds more: [Service] IPAddressAllow=203.0.113.0/24
IPAddressDeny=any
IPAddressAllow={ip_allow}

[Install]
WantedBy=multi-user.target
"""


def _absolute(path: str, what: str) -> str:
    pure = PurePosixPath(path)
    if not pure.is_absolute() or any(c in path for c in " \t\n\"'\\%$;"):
        raise ServiceError(f"{what} must be an absolute path without spaces or quotes: {path!r}")
    return str(pure)


def _ip_entry(entry: str) -> str:
    if entry in _SPECIAL_IP:
        return entry
    try:
        return str(ipaddress.ip_network(entry, strict=False))
    except ValueError as err:
        raise ServiceError(f"not an address or prefix for IPAddressAllow=: {entry!r}") from err


@dataclass(frozen=True)
class UnitSettings:
    """What differs between installations.

    Attributes:
        exec_path: the absolute path of the ``offboard`` console script (the venv's).
        user: the account the daemon runs as (a system user; also its group).
        config: the absolute path of the YAML config.
        log_dir: the absolute path of the log directory (``LogsDirectory=offboard`` is
            ``/var/log/offboard``).
        ip_allow: the ``IPAddressAllow=`` entries (addresses, prefixes, ``localhost``,
            ``link-local``, ``multicast``).
        doc_path: the file ``Documentation=`` points at.
    """

    exec_path: str = f"{DEFAULT_PREFIX}/bin/offboard"
    user: str = DEFAULT_USER
    config: str = DEFAULT_CONFIG
    log_dir: str = DEFAULT_LOG_DIR
    ip_allow: tuple[str, ...] = field(default=DEFAULT_IP_ALLOW)
    doc_path: str = DOC_PATH

    @property
    def protect_home(self) -> str:
        """``yes``, or ``read-only`` when the venv lives under /home, /root or /run/user."""
        under_home = any(
            self.exec_path == d or self.exec_path.startswith(d + "/") for d in _HOME_DIRS
        )
        return "read-only" if under_home else "yes"


def render_unit(settings: UnitSettings) -> str:
    """The unit file's text for ``settings``.

    Raises:
        ServiceError: a path is not absolute (or holds a space, a quote, ``%``, ``$``), the
            user name is not a valid system user name, an IPAddressAllow= entry is not an
            address or prefix.
    """
    if not _USER_NAME.fullmatch(settings.user) or settings.user == "root":
        raise ServiceError(f"not a system user name to run as: {settings.user!r}")
    if not settings.ip_allow:
        raise ServiceError("IPAddressAllow= needs at least one entry (localhost)")
    return TEMPLATE.format(
        exec_start=_absolute(settings.exec_path, "ExecStart"),
        config=_absolute(settings.config, "the config"),
        log_dir=_absolute(settings.log_dir, "the log directory"),
        doc_path=_absolute(settings.doc_path, "Documentation="),
        user=settings.user,
        protect_home=settings.protect_home,
        ip_allow=" ".join(_ip_entry(e) for e in settings.ip_allow),
    )


__all__ = [
    "DEFAULT_CONFIG",
    "DEFAULT_IP_ALLOW",
    "DEFAULT_LOG_DIR",
    "DEFAULT_PREFIX",
    "DEFAULT_USER",
    "DOC_PATH",
    "TEMPLATE",
    "UnitSettings",
    "render_unit",
]
