"""Reading an autopilot adapter's parameters from the vehicle: PARAM_REQUEST_READ with retries.

:class:`ParamReader` keeps what is read of the adapter's :class:`~offboard.core.autopilots.
base.ParamSpec` list. The daemon asks it each housekeeping pass which names to (re)request
(:meth:`ParamReader.due`: every :data:`RETRY_S` until answered, at most :data:`TRIES`
times, then given up: ``unavailable``), hands it each PARAM_VALUE (:meth:`ParamReader.on_value`:
decoded with the adapter's encoding, :mod:`offboard.mavlink.params`, and checked finite and
within the spec's range, else ``refused``: never used), and gives the session the
:class:`~offboard.core.autopilots.base.ParamReadings` when they change. A vehicle restart
reads everything again (:meth:`ParamReader.restart`). Time is an argument (monotonic s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from offboard.core.autopilots.base import ParamReadings, ParamSpec
from offboard.errors import MessageError
from offboard.mavlink.messages.param import ParamValue
from offboard.mavlink.params import ParamEncoding, decode_param_value

RETRY_S = 0.5
"""An unanswered PARAM_REQUEST_READ is sent again after this long, s."""
TRIES = 6
"""Requests per parameter before it is given up (3 s at RETRY_S)."""


@dataclass
class _Reading:
    spec: ParamSpec
    tries: int = 0
    next_s: float = 0.0
    value: float | None = None
    refused: float | None = None
    given_up: bool = False

    @property
    def settled(self) -> bool:
        return self.value is not None or self.refused is not None or self.given_up


class ParamReader:
    """What is read of an adapter's parameters (module docstring).

    Args:
        specs: the adapter's parameters.
        encoding: how the vehicle encodes integers.
        retry_s: re-request period, s.
        tries: requests per parameter before giving up.
    """

    def __init__(
        self,
        specs: tuple[ParamSpec, ...],
        encoding: ParamEncoding,
        retry_s: float = RETRY_S,
        tries: int = TRIES,
    ) -> None:
        self.specs = specs
        self.encoding = encoding
        self.retry_s = retry_s
        self.tries = tries
        self._readings = {spec.name: _Reading(spec) for spec in specs}
        self.changed = False
        """The readings changed since :meth:`take_changes` was last called."""
        self.requests = 0

    def restart(self, now_s: float) -> None:
        """Forget everything read (the vehicle restarted): read it all again from ``now_s``."""
        self._readings = {spec.name: _Reading(spec, next_s=now_s) for spec in self.specs}
        self.changed = True

    def due(self, now_s: float) -> list[str]:
        """The names to request now (each counts as one try); gives up those out of tries."""
        out: list[str] = []
        for name, reading in self._readings.items():
            if reading.settled or now_s < reading.next_s:
                continue
            if reading.tries >= self.tries:
                reading.given_up = True
                self.changed = True
                continue
            reading.tries += 1
            reading.next_s = now_s + self.retry_s
            out.append(name)
        self.requests += len(out)
        return out

    def on_value(self, value: ParamValue) -> bool:
        """A PARAM_VALUE: True if it is one of ours (decoded, checked, kept)."""
        reading = self._readings.get(value.param_id)
        if reading is None:
            return False
        try:
            decoded = decode_param_value(value.value, value.param_type, self.encoding)
        except MessageError:
            decoded = math.nan
        if reading.spec.accepts(decoded):
            new_value, new_refused = decoded, None
        else:
            new_value, new_refused = None, decoded
        if (new_value, new_refused) != (reading.value, reading.refused) or reading.given_up:
            self.changed = True
        reading.value, reading.refused, reading.given_up = new_value, new_refused, False
        return True

    @property
    def readings(self) -> ParamReadings:
        """The values read, the names given up and the values refused."""
        r = self._readings.values()
        return ParamReadings(
            values={x.spec.name: x.value for x in r if x.value is not None},
            unavailable=frozenset(x.spec.name for x in r if x.given_up),
            refused={x.spec.name: x.refused for x in r if x.refused is not None},
        )

    @property
    def settled(self) -> bool:
        """Every parameter is read, refused or given up."""
        return all(r.settled for r in self._readings.values())

    def take_changes(self) -> ParamReadings | None:
        """The readings if they changed since the last call, else None."""
        if not self.changed:
            return None
        self.changed = False
        return self.readings


__all__ = ["RETRY_S", "TRIES", "ParamReader"]
