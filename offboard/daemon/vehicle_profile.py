"""Which autopilot the vehicle runs, what the daemon sends it, and its parameters (shell).

:class:`VehicleProfile` picks the autopilot adapter (:func:`~offboard.core.autopilots.
adapter_for`) from the vehicle's HEARTBEAT, refuses a vehicle none knows (today's text:
``SLUGS takes no motor commands: not flying it``) or one whose autopilot does not take the
configured ``daemon.output_mode``, and says which one it flies (``vehicle: PX4, output
attitude_rate``). It builds the output encoder (:mod:`offboard.core.output`) for the mode,
reads the adapter's parameters (:class:`~offboard.daemon.vehicle_params.ParamReader`) and
hands them to the session (which checks them before an arm) and the hover throttle to the
encoder. Nothing here is on the state-to-command path: the tick only calls the encoder.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable

from offboard.config import Config
from offboard.core.autopilots import AutopilotAdapter, OutputMode, ParamReadings, adapter_for
from offboard.core.model import VehicleParams
from offboard.core.output import OutputEncoder, Setpoint, make_encoder
from offboard.core.safety import Severity
from offboard.core.session.machine import VehicleSession
from offboard.daemon.links import VehicleLink
from offboard.daemon.vehicle_params import ParamReader
from offboard.mavlink.messages.enums import autopilot_name
from offboard.mavlink.messages.param import ParamValue

_LOG = logging.getLogger("offboard.daemon.loop")

OUTPUT_MODE_KEY = "daemon.output_mode"


class VehicleProfile:
    """The vehicle's adapter, output encoder and parameters (module docstring).

    Args:
        config: the whole configuration.
        vehicle: the vehicle link (parameter requests go out on it).
        session: the vehicle session (its adapter and parameters are set from here).
        status_text: sends a STATUSTEXT to ground stations and logs it.
        counters: the daemon's counters.
    """

    def __init__(
        self,
        config: Config,
        vehicle: VehicleLink,
        session: VehicleSession,
        status_text: Callable[[int, str], None],
        counters: Counter[str],
    ) -> None:
        self.config = config
        self.vehicle = vehicle
        self.session = session
        self._status_text = status_text
        self.counters = counters
        self.params = VehicleParams.from_config(config.vehicle)
        self.adapter: AutopilotAdapter | None = None
        self.autopilot: int | None = None
        """HEARTBEAT.autopilot of the adapter in use."""
        self.encoder: OutputEncoder | None = None
        self.idle: Setpoint | None = None
        self.hover: Setpoint | None = None
        self.reader: ParamReader | None = None
        self.hover_throttle: float | None = None
        self._refused: set[int] = set()

    @property
    def mode(self) -> OutputMode | None:
        """The output mode in use (None: no vehicle accepted yet)."""
        return None if self.encoder is None else self.encoder.mode

    def accept(self, now_s: float, autopilot: int, may_change: bool) -> bool:
        """A HEARTBEAT with ``autopilot``: whether the daemon may talk to this vehicle.

        Args:
            now_s: monotonic time, s.
            autopilot: HEARTBEAT.autopilot (MAV_AUTOPILOT).
            may_change: the session is not flying: a new autopilot may replace the old one.
        """
        if autopilot == self.autopilot:
            return True
        if self.autopilot is not None and not may_change:
            return False  # another autopilot in the middle of a flight: not ours
        if autopilot in self._refused:
            return False
        adapter = adapter_for(autopilot, self.config.link.motor_command_autopilots)
        if adapter is None:
            self._refuse(autopilot, "vehicle autopilot unknown; not commanding it", "")
            return False
        configured = self.config.daemon.output_mode
        mode: OutputMode = adapter.output_modes[0] if configured == "auto" else configured
        if mode not in adapter.output_modes:
            self._refuse(
                autopilot,
                f"{adapter.name} does not take {OUTPUT_MODE_KEY} {mode}; not commanding it",
                f"{OUTPUT_MODE_KEY}: {adapter.name} takes no {mode}",
            )
            return False
        self._use(now_s, autopilot, adapter, mode)
        return True

    def _refuse(self, autopilot: int, log: str, text: str) -> None:
        self._refused.add(autopilot)
        self.counters["vehicle_autopilot_refused"] += 1
        name = autopilot_name(autopilot)
        _LOG.error(log, extra={"fields": {"autopilot": name}})
        short = name.removeprefix("MAV_AUTOPILOT_")
        self._status_text(
            Severity.CRITICAL, text or f"{short} takes no motor commands: not flying it"
        )

    def _use(
        self, now_s: float, autopilot: int, adapter: AutopilotAdapter, mode: OutputMode
    ) -> None:
        self.autopilot, self.adapter = autopilot, adapter
        self.session.autopilot = adapter
        self.reader = ParamReader(adapter.parameters, adapter.param_encoding)
        self.reader.restart(now_s)
        self.hover_throttle = None
        self.session.on_vehicle_params(ParamReadings())
        self._build(mode)
        fields = {"autopilot": adapter.name, "output_mode": mode}
        _LOG.info("vehicle autopilot", extra={"fields": fields})
        self._status_text(Severity.NOTICE, f"vehicle: {adapter.name}, output {mode}")

    def _build(self, mode: OutputMode) -> None:
        mpc = self.config.mpc
        self.encoder = make_encoder(
            mode,
            self.params,
            mpc.period_s,
            mpc.hover_altitude_m,
            self.config.daemon.motor_channels,
            self.hover_throttle,
        )
        self.idle, self.hover = self.encoder.idle(), self.encoder.hover()

    def on_param(self, value: ParamValue) -> None:
        """A PARAM_VALUE of the vehicle (ours are kept; others ignored)."""
        if self.reader is not None and self.reader.on_value(value):
            self.counters["vehicle_params_received"] += 1

    def poll(self, now_s: float) -> None:
        """Housekeeping: request the parameters due, hand changed readings on."""
        reader = self.reader
        if reader is None or self.adapter is None:
            return
        for name in reader.due(now_s):
            self.vehicle.request_param(name)
        readings = reader.take_changes()
        if readings is None:
            return
        self.session.on_vehicle_params(readings)
        configured = self.config.autopilot.hover_throttle
        hover = self.adapter.hover_throttle(readings, configured)
        if hover is not None and hover != self.hover_throttle and self.encoder is not None:
            self.hover_throttle = hover
            self._build(self.encoder.mode)
        if reader.settled:
            fields = {
                "values": dict(readings.values),
                "unavailable": sorted(readings.unavailable),
                "refused": dict(readings.refused),
                "hover_throttle": self.hover_throttle,
            }
            bad = readings.unavailable or readings.refused
            _LOG.log(
                logging.WARNING if bad else logging.INFO,
                "vehicle parameters",
                extra={"fields": fields},
            )

    def on_vehicle_restart(self, now_s: float) -> None:
        """The vehicle restarted: read its parameters again (the hover throttle in use stays
        until a new one is read)."""
        if self.reader is not None:
            self.reader.restart(now_s)


__all__ = ["OUTPUT_MODE_KEY", "VehicleProfile"]
