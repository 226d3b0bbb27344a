"""When the daemon takes a new signing key from a ground station (SETUP_SIGNING): pure rules.

A SETUP_SIGNING is accepted only when all of these hold, checked in this order (the first
that fails is the reason the GCS is told, in a STATUSTEXT):

1. signing is on for the GCS link (``link.gcs_signing``): there is a key file to replace;
2. the message was signed with the current key, and fresh (not a replay);
3. its sender is an authorised ground station (:func:`default_authorised`: system id 255,
   QGroundControl / MAVProxy / ``offboard mission``, or 245, MAVSDK; the daemon's GCS
   authorisation policy replaces it when it has one);
4. the vehicle is not armed (a key change mid-flight could cut the GCS off the vehicle);
5. the key is not all zero: the MAVLink spec reads that as "disable signing", which would
   let anyone command the vehicle after one signed message; signing is turned off only by
   removing ``link.gcs_signing`` from the config, never over the link.

An accepted key replaces the key file (mode 0600, atomically) and is in force at once, for
what the link sends and receives; our signing timestamp is at least the message's
``initial_timestamp``.
"""

from __future__ import annotations

from offboard.mavlink.messages.peer import Peer
from offboard.mavlink.messages.signing import SetupSigning

DEFAULT_AUTHORISED_SYSIDS = (255, 245)
"""Ground stations allowed to set up signing by default: QGroundControl, MAVProxy and
``offboard mission`` (255), MAVSDK (245)."""


def default_authorised(sender: Peer) -> bool:
    """Whether ``sender`` is one of the default authorised ground stations."""
    return sender.system_id in DEFAULT_AUTHORISED_SYSIDS


def refusal(request: SetupSigning, signing_on: bool, authorised: bool, armed: bool) -> str | None:
    """Why ``request`` is refused (a STATUSTEXT's worth, at most 50 characters), or None
    when it is accepted.

    Args:
        request: the SETUP_SIGNING received.
        signing_on: whether the GCS link signs (has a key file).
        authorised: whether its sender may command the daemon.
        armed: whether the vehicle is armed.
    """
    if not signing_on:
        return "SETUP_SIGNING refused: signing is off"
    if not request.signed:
        return "SETUP_SIGNING refused: not signed"
    if not authorised:
        return "SETUP_SIGNING refused: not authorised"
    if armed:
        return "SETUP_SIGNING refused: vehicle armed"
    if request.disables:
        return "SETUP_SIGNING refused: cannot disable signing"
    return None


__all__ = ["DEFAULT_AUTHORISED_SYSIDS", "default_authorised", "refusal"]
