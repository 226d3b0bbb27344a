"""The daemon's MAVLink 2 signing: both links' keys and timestamps, and SETUP_SIGNING.

Built at start from ``link.gcs_signing`` and ``link.vehicle_signing``
(:class:`~offboard.config.schema.SigningConfig`): each configured link gets its key (the file
checked: :func:`offboard.io.signing_store.read_key`) and its saved timestamps, handed to its
endpoint (:func:`offboard.io.endpoint.open_endpoint`), which then signs everything it sends
and refuses what is not signed (:mod:`offboard.io.link_signing`). The loop calls
:meth:`DaemonSigning.poll` (the timestamps saved every couple of seconds when they changed)
and :meth:`DaemonSigning.close` (saved durably at exit), and hands it the SETUP_SIGNING
requests of the GCS link (:meth:`DaemonSigning.on_setup`; the rules:
:mod:`offboard.core.setup_signing`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

from offboard.config import Config
from offboard.config.schema import SigningConfig
from offboard.core.setup_signing import default_authorised, refusal
from offboard.io.counters import LinkCounters
from offboard.io.signing_store import SavedSigning, write_key
from offboard.mavlink.messages import Peer
from offboard.mavlink.messages.enums import MAV_SEVERITY_NOTICE, MAV_SEVERITY_WARNING
from offboard.mavlink.messages.signing import SetupSigning
from offboard.mavlink.signing import LinkSigning

_LOG = logging.getLogger("offboard.daemon.signing")

SIGNING_COUNTERS = ("rx_unsigned", "rx_bad_signature", "rx_replayed", "rx_allowed_unsigned")
"""The endpoint counters the run summary shows (as ``gcs_rx_unsigned`` ...) for a signing
link."""


def state_path(config: Config, name: str, signing: SigningConfig) -> Path:
    """Where link ``name``'s signing timestamps are kept: ``timestamp_file``, else
    ``signing-NAME.json`` beside ``mission.storage_path``."""
    if signing.timestamp_file is not None:
        return Path(signing.timestamp_file)
    return Path(config.mission.storage_path).parent / f"signing-{name}.json"


class DaemonSigning:
    """Both links' signing (either may be off; :meth:`from_config` builds it).

    Args:
        links: the signing links by name (``gcs``, ``vehicle``); none: signing off on both,
            SETUP_SIGNING refused.
        authorised: who may set up signing (default: :func:`default_authorised`).
    """

    def __init__(
        self,
        links: Mapping[str, SavedSigning] | None = None,
        authorised: Callable[[Peer], bool] = default_authorised,
    ) -> None:
        self.links: dict[str, SavedSigning] = dict(links or {})
        self.authorised = authorised
        self.keys_replaced = 0
        self.setup_refused = 0

    @classmethod
    def from_config(
        cls, config: Config, authorised: Callable[[Peer], bool] = default_authorised
    ) -> DaemonSigning:
        """The signing of ``link.gcs_signing`` and ``link.vehicle_signing``.

        Raises:
            ConfigError: a key file or a timestamp file is refused (its path named).
        """
        links: dict[str, SavedSigning] = {}
        named = (("gcs", config.link.gcs_signing), ("vehicle", config.link.vehicle_signing))
        for name, cfg in named:
            if cfg is None:
                continue
            links[name] = SavedSigning.open(
                name,
                cfg.key_file,
                cfg.allow_unsigned,
                cfg.link_id,
                state_path(config, name, cfg),
                f"link.{name}_signing.key_file",
            )
        return cls(links, authorised)

    def for_link(self, name: str) -> LinkSigning | None:
        """The signing state of link ``name`` (``gcs`` or ``vehicle``) for its endpoint."""
        saved = self.links.get(name)
        return None if saved is None else saved.signing

    def poll(self, now_s: float) -> None:
        """Save changed timestamps when their period is up (``now_s``: monotonic s)."""
        for saved in self.links.values():
            saved.poll(now_s)

    def close(self) -> None:
        """Save every link's timestamps durably (at exit)."""
        for saved in self.links.values():
            saved.save(durable=True)

    def on_setup(
        self,
        requests: Iterable[SetupSigning],
        armed: bool,
        tell: Callable[[int, str], object],
    ) -> None:
        """Apply or refuse each SETUP_SIGNING of the GCS link, telling the GCS
        (``tell(severity, text)``: a STATUSTEXT) either way."""
        saved = self.links.get("gcs")
        for request in requests:
            why = refusal(request, saved is not None, self.authorised(request.source), armed)
            if why is None and saved is not None:
                why = self._replace_key(saved, request)
            if why is not None or saved is None:
                why = why or "SETUP_SIGNING refused: signing is off"
                self.setup_refused += 1
                _LOG.warning(
                    "SETUP_SIGNING refused",
                    extra={"fields": {"reason": why, "source": str(request.source)}},
                )
                tell(MAV_SEVERITY_WARNING, why)
                continue
            self.keys_replaced += 1
            _LOG.info(
                "signing key replaced",
                extra={"fields": {"source": str(request.source), "path": str(saved.key_path)}},
            )
            tell(MAV_SEVERITY_NOTICE, "Signing key replaced")

    @staticmethod
    def _replace_key(saved: SavedSigning, request: SetupSigning) -> str | None:
        """Store the new key, then put it in force; the reason if it could not be stored."""
        try:
            write_key(saved.key_path, request.secret_key)
        except (OSError, ValueError) as err:
            _LOG.error(
                "signing key not stored",
                extra={"fields": {"path": str(saved.key_path), "error": str(err)}},
            )
            return "SETUP_SIGNING refused: key not stored"
        saved.signing.set_key(request.secret_key, request.initial_timestamp)
        saved.save(durable=True)
        return None

    def counters(self, endpoints: Iterable[tuple[str, LinkCounters]]) -> dict[str, int]:
        """The run summary's signing counters of the signing links among ``endpoints``."""
        out: dict[str, int] = {}
        for name, counters in endpoints:
            if name not in self.links:
                continue
            for key in SIGNING_COUNTERS:
                out[f"{name}_{key}"] = int(getattr(counters, key))
            out[f"{name}_signing_save_errors"] = self.links[name].save_errors
        if self.keys_replaced or self.setup_refused:
            out["signing_keys_replaced"] = self.keys_replaced
            out["signing_setup_refused"] = self.setup_refused
        return out


__all__ = ["SIGNING_COUNTERS", "DaemonSigning", "state_path"]
