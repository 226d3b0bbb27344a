"""The vehicle on a ground station's map, and the session's states as its modes.

:class:`GcsMap` sends on the daemon's GCS link, at the rates of :data:`GCS_STREAM_RATES_HZ`
(one table; :meth:`GcsMap.set_rate` changes them, e.g. for SET_MESSAGE_INTERVAL):

* GLOBAL_POSITION_INT (5 Hz), HOME_POSITION, GPS_GLOBAL_ORIGIN (1 Hz): the vehicle's local
  NED position mapped about the configured origin (``mission.home_latitude_deg`` /
  ``home_longitude_deg`` / ``home_altitude_m``: the one origin of the local frame, which global
  mission items use too; :mod:`offboard.core.geo`). Without an origin none of the three is
  sent. Home is the origin until the vehicle arms; then where it armed.
* EXTENDED_SYS_STATE (1 Hz: MAV_VTOL_STATE_MC, the landed state of the session state) and
  VFR_HUD (1 Hz: ground speed, heading, throttle % of the motors' maximum thrust, altitude
  AMSL, climb rate);
* SYS_STATUS (1 Hz) with the daemon's health bits (:mod:`offboard.core.sys_health`), from the
  daemon's own component (the vehicle's SYS_STATUS is relayed from its own);
* CURRENT_MODE (1 Hz and at once on every change of session state) and, on request,
  AVAILABLE_MODES (:mod:`offboard.core.session.standard_modes`).

Everything but SYS_STATUS speaks for the vehicle's autopilot component (compid 1), as the
mission protocol does (ground stations read the vehicle's state from the component they talk
to). :meth:`GcsMap.on_gcs` answers MAV_CMD_REQUEST_MESSAGE for these messages and
MAV_CMD_GET_HOME_POSITION; :meth:`GcsMap.answer_request` is the same as a hook for another
REQUEST_MESSAGE handler.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

from offboard.config import Config
from offboard.core.control.base import ControlStatus
from offboard.core.geo import GeoPoint, global_from_local_ned
from offboard.core.model import PSI, XD, YD, ZD, FloatArray, X, Y, Z
from offboard.core.session.machine import VehicleSession
from offboard.core.session.modes import SessionState
from offboard.core.session.standard_modes import (
    AVAILABLE_MODE_ORDER,
    GCS_MODES,
    heartbeat_custom_mode,
    landed_state,
    mode_properties,
)
from offboard.core.state import CompleteState
from offboard.core.sys_health import HealthInputs, health_bits
from offboard.daemon.links import GcsLink, GcsRequest, VehicleLink
from offboard.errors import LinkError
from offboard.mavlink.codec import Encodable
from offboard.mavlink.messages import CommandAck, CommandInt, CommandLong, Peer
from offboard.mavlink.messages.enums import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MSG_ID_SYS_STATUS,
)
from offboard.mavlink.messages.map import (
    MSG_ID_AVAILABLE_MODES,
    MSG_ID_CURRENT_MODE,
    MSG_ID_EXTENDED_SYS_STATE,
    MSG_ID_GLOBAL_POSITION_INT,
    MSG_ID_GPS_GLOBAL_ORIGIN,
    MSG_ID_HOME_POSITION,
    MSG_ID_VFR_HUD,
    AvailableMode,
    CurrentMode,
    ExtendedSysState,
    GlobalOrigin,
    GlobalPosition,
    HomePosition,
    SystemHealth,
    VfrHud,
)

MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_VTOL_STATE_MC = 3
MAX_STREAM_RATE_HZ = 50.0
"""No stream of this module goes faster (SET_MESSAGE_INTERVAL is bounded by it), Hz."""

GCS_STREAM_RATES_HZ: dict[int, float] = {
    MSG_ID_GLOBAL_POSITION_INT: 5.0,
    MSG_ID_HOME_POSITION: 1.0,
    MSG_ID_GPS_GLOBAL_ORIGIN: 1.0,
    MSG_ID_EXTENDED_SYS_STATE: 1.0,
    MSG_ID_VFR_HUD: 1.0,
    MSG_ID_SYS_STATUS: 1.0,
    MSG_ID_CURRENT_MODE: 1.0,
}
"""Default rate of each stream, Hz (0: off). The one place they are set."""
REQUESTABLE = frozenset({*GCS_STREAM_RATES_HZ, MSG_ID_AVAILABLE_MODES})
"""Messages MAV_CMD_REQUEST_MESSAGE may ask of :class:`GcsMap`."""
_GEO_MESSAGES = frozenset(
    {MSG_ID_GLOBAL_POSITION_INT, MSG_ID_HOME_POSITION, MSG_ID_GPS_GLOBAL_ORIGIN, MSG_ID_VFR_HUD}
)
"""Messages that need the configured origin."""


class MapHost(Protocol):
    """What the map needs of the daemon."""

    config: Config
    session: VehicleSession
    vehicle: VehicleLink
    latest: CompleteState | None
    heartbeat_s: float | None
    commanding: bool

    @property
    def gcs(self) -> GcsLink | None:
        """The GCS link, or None."""
        ...

    @property
    def throttle(self) -> float | None:
        """The last command's thrust as a fraction of the motors' maximum (None: none)."""
        ...

    @property
    def rung(self) -> ControlStatus:
        """The ladder rung of the last commanded tick."""
        ...

    @property
    def stale_after_s(self) -> float:
        """A state older than this is stale, s."""
        ...


class GcsMap:
    """The map and mode streams (see the module docstring).

    Args:
        host: the daemon.
        clock: monotonic clock, s.
    """

    def __init__(self, host: MapHost, clock: Callable[[], float]) -> None:
        self.host = host
        self.clock = clock
        link = host.config.link
        self.autopilot = Peer(link.system_id, link.vehicle_component_id)
        """Who the map speaks for: the vehicle's autopilot component."""
        self.daemon = Peer(link.system_id, link.component_id)
        mission = host.config.mission
        self.origin: GeoPoint | None = None
        if mission.home_latitude_deg is not None and mission.home_longitude_deg is not None:
            self.origin = GeoPoint(
                mission.home_latitude_deg, mission.home_longitude_deg, mission.home_altitude_m
            )
        self.rates_hz = dict(GCS_STREAM_RATES_HZ)
        self._due_s = dict.fromkeys(self.rates_hz, 0.0)
        self.home_ned_m = (0.0, 0.0, 0.0)
        """Home in the local NED frame, m: the origin until the vehicle arms."""
        self._home_usec = 0
        self._last_state: SessionState | None = None
        self._was_armed = False
        self.sent: dict[int, int] = dict.fromkeys(REQUESTABLE, 0)
        """Messages sent, by id."""
        self.unsendable = 0
        """Messages that could not be built (hand-built frames on a signed link)."""

    # ------------------------------------------------------------------ rates
    def set_rate(self, message_id: int, rate_hz: float) -> bool:
        """Stream ``message_id`` at ``rate_hz`` (0: off); False (nothing changed) if it is
        not one of this module's streams or the rate is not in [0, 50] Hz."""
        if message_id not in self.rates_hz or not 0.0 <= rate_hz <= MAX_STREAM_RATE_HZ:
            return False
        self.rates_hz[message_id] = rate_hz
        self._due_s[message_id] = 0.0
        return True

    def interval_us(self, message_id: int) -> int | None:
        """The stream's interval, us (-1: off), or None if it is not one of ours."""
        rate = self.rates_hz.get(message_id)
        if rate is None:
            return None
        return -1 if rate == 0.0 else round(1e6 / rate)

    @property
    def next_due_s(self) -> float:
        """When the next stream message is due (monotonic s; never without a GCS link)."""
        if self.host.gcs is None:
            return math.inf
        due = [self._due_s[m] for m, r in self.rates_hz.items() if r > 0.0]
        return min(due) if due else math.inf

    # ------------------------------------------------------------------ streams
    def poll(self, now: float) -> None:
        """Send what is due, and CURRENT_MODE at once on a change of session state."""
        self._track_home()
        state = self.host.session.state
        if state is not self._last_state:
            self._last_state = state
            self._send(self._current_mode())
            self._due_s[MSG_ID_CURRENT_MODE] = now + self._period(MSG_ID_CURRENT_MODE)
        for message_id, rate in self.rates_hz.items():
            if rate <= 0.0 or now < self._due_s[message_id]:
                continue
            due = self._due_s[message_id] + 1.0 / rate
            self._due_s[message_id] = due if due > now else now + 1.0 / rate
            for value in self._build(message_id):
                self._send(value)

    def _period(self, message_id: int) -> float:
        rate = self.rates_hz[message_id]
        return math.inf if rate <= 0.0 else 1.0 / rate

    def _send(self, value: Encodable) -> None:
        gcs = self.host.gcs
        if gcs is None:
            return
        try:
            delivered = gcs.send(value)
        except LinkError:  # AVAILABLE_MODES / CURRENT_MODE are hand-built: never signed
            self.unsendable += 1
            return
        message_id = _MESSAGE_IDS.get(type(value))
        if delivered and message_id is not None:
            self.sent[message_id] += 1

    def _track_home(self) -> None:
        """Home is where the vehicle armed (its position then), else the origin."""
        armed = self.host.session.armed
        latest = self.host.latest
        if armed and not self._was_armed and latest is not None:
            x = latest.state
            self.home_ned_m = (float(x[X]), -float(x[Y]), -float(x[Z]))
            self._home_usec = latest.time_boot_ms * 1000
        self._was_armed = armed

    def _build(self, message_id: int) -> list[Encodable]:
        """The message(s) of one stream now (none if there is nothing true to say)."""
        if message_id == MSG_ID_CURRENT_MODE:
            return [self._current_mode()]
        if message_id == MSG_ID_SYS_STATUS:
            return [self._health()]
        if message_id == MSG_ID_EXTENDED_SYS_STATE:
            return [self._extended_sys_state()]
        origin = self.origin
        if origin is None:
            return []
        if message_id == MSG_ID_GPS_GLOBAL_ORIGIN:
            return [GlobalOrigin(self.autopilot, origin.lat_deg, origin.lon_deg, origin.alt_m, 0)]
        if message_id == MSG_ID_HOME_POSITION:
            home = global_from_local_ned(origin, *self.home_ned_m)
            return [
                HomePosition(
                    self.autopilot,
                    home.lat_deg,
                    home.lon_deg,
                    home.alt_m,
                    self.home_ned_m,
                    self._home_usec,
                )
            ]
        latest = self.host.latest
        if latest is None:
            return []
        if message_id == MSG_ID_GLOBAL_POSITION_INT:
            return [self._global_position(origin, latest)]
        if message_id == MSG_ID_VFR_HUD:
            return [self._vfr_hud(origin, latest.state)]
        return []

    def _global_position(self, origin: GeoPoint, latest: CompleteState) -> GlobalPosition:
        x = latest.state
        north, east, down = float(x[X]), -float(x[Y]), -float(x[Z])
        point = global_from_local_ned(origin, north, east, down)
        return GlobalPosition(
            self.autopilot,
            latest.time_boot_ms,
            point.lat_deg,
            point.lon_deg,
            point.alt_m,
            self.home_ned_m[2] - down,
            (float(x[XD]), -float(x[YD]), -float(x[ZD])),
            _heading_deg(x),
        )

    def _vfr_hud(self, origin: GeoPoint, x: FloatArray) -> VfrHud:
        speed = math.hypot(float(x[XD]), float(x[YD]))
        throttle = self.host.throttle
        return VfrHud(
            self.autopilot,
            speed,
            speed,
            round(_heading_deg(x)) % 360,
            0 if throttle is None else round(100.0 * throttle),
            origin.alt_m + float(x[Z]),
            float(x[ZD]),
        )

    def _extended_sys_state(self) -> ExtendedSysState:
        latest = self.host.latest
        height = None if latest is None else float(latest.state[Z]) + self.home_ned_m[2]
        landed = landed_state(self.host.session.state, height)
        return ExtendedSysState(self.autopilot, MAV_VTOL_STATE_MC, landed)

    def _health(self) -> SystemHealth:
        host = self.host
        now = self.clock()
        latest = host.latest
        heartbeat_s = host.heartbeat_s
        inputs = HealthInputs(
            session=host.session.state,
            armed=host.session.armed,
            state_seen=latest is not None,
            state_fresh=latest is not None and now - latest.received_s <= host.stale_after_s,
            vehicle_seen=heartbeat_s is not None,
            heartbeat_fresh=heartbeat_s is not None
            and now - heartbeat_s <= host.config.link.heartbeat_timeout_s,
            commanding=host.commanding,
            rung=host.rung,
        )
        present, enabled, healthy = health_bits(inputs)
        return SystemHealth(self.daemon, present, enabled, healthy, 0, host.vehicle.rejected)

    # ------------------------------------------------------------------ modes
    def _current_mode(self) -> CurrentMode:
        state = self.host.session.state
        standard = GCS_MODES[state].standard_mode
        return CurrentMode(self.autopilot, standard, heartbeat_custom_mode(state), 0)

    def available_modes(self, index: int = 0) -> tuple[AvailableMode, ...]:
        """AVAILABLE_MODES: every mode (``index`` 0) or the one of ``index`` (1-based; none if
        out of range)."""
        count = len(AVAILABLE_MODE_ORDER)
        out = []
        for i, state in enumerate(AVAILABLE_MODE_ORDER, start=1):
            if index in (0, i):
                mode = GCS_MODES[state]
                out.append(
                    AvailableMode(
                        self.autopilot,
                        count,
                        i,
                        mode.standard_mode,
                        heartbeat_custom_mode(state),
                        mode_properties(state),
                        mode.name,
                    )
                )
        return tuple(out)

    # ------------------------------------------------------------------ requests
    def answer_request(self, message_id: int, param2: float = 0.0) -> bool:
        """Send ``message_id`` now if it is one of this module's and there is something true
        to say (True), else False (the caller answers the request).

        ``param2`` of AVAILABLE_MODES is the mode index (0: all).
        """
        values = self._requested(message_id, param2)
        for value in values:
            self._send(value)
        return bool(values)

    def _requested(self, message_id: int, param2: float) -> list[Encodable]:
        if message_id == MSG_ID_AVAILABLE_MODES:
            index = int(param2) if math.isfinite(param2) and param2 == int(param2) else -1
            if not 0 <= index <= len(AVAILABLE_MODE_ORDER):
                return []
            return list(self.available_modes(index))
        if message_id not in self.rates_hz:
            return []
        return self._build(message_id)

    def on_gcs(self, msg: GcsRequest) -> bool:
        """Answer MAV_CMD_REQUEST_MESSAGE (for a message of ours) and GET_HOME_POSITION
        addressed to us or the vehicle's autopilot: COMMAND_ACK, then the message. True if
        answered; anything else is left to the session and the GCS handler."""
        if not isinstance(msg, CommandLong | CommandInt):
            return False
        target = msg.target
        link = self.host.config.link
        ours = (link.component_id, link.vehicle_component_id)
        if target.system_id not in (0, link.system_id) or target.component_id not in (0, *ours):
            return False
        p = [float(v) for v in msg.params] + [0.0] * 7
        if msg.command == MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(msg, p[0], p[1])
        if msg.command == MAV_CMD_GET_HOME_POSITION:
            message_id = MSG_ID_HOME_POSITION
        elif msg.command == MAV_CMD_REQUEST_MESSAGE and math.isfinite(p[0]):
            message_id = int(p[0]) if p[0] == int(p[0]) else -1
        else:
            return False
        if message_id not in REQUESTABLE:
            return False
        sender = self.autopilot if target.component_id != link.component_id else self.daemon
        values = self._requested(message_id, p[1])
        if values:
            result = MAV_RESULT_ACCEPTED
        elif self.origin is None and message_id in _GEO_MESSAGES:
            result = MAV_RESULT_DENIED  # no origin configured: never
        else:
            result = MAV_RESULT_TEMPORARILY_REJECTED  # no vehicle state yet, a bad index
        gcs = self.host.gcs
        if gcs is not None:
            gcs.send(CommandAck(sender, msg.source, msg.command, result), sender)
        for value in values:
            self._send(value)
        return True

    def _set_interval(self, msg: CommandLong | CommandInt, id_param: float, us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL for one of this module's streams (param2: interval,
        us; -1 stops, 0 restores the default); False for any other message (left to the
        relay's limiter, :mod:`offboard.daemon.stream_rates`). SYS_STATUS is both ours and
        the vehicle's relayed one: the interval applies to both."""
        if not (math.isfinite(id_param) and id_param == int(id_param)):
            return False
        message_id = int(id_param)
        if message_id not in self.rates_hz:
            return False
        if not math.isfinite(us):
            result = MAV_RESULT_DENIED
        elif us == -1.0:
            result = MAV_RESULT_ACCEPTED if self.set_rate(message_id, 0.0) else MAV_RESULT_DENIED
        elif us == 0.0:
            default = GCS_STREAM_RATES_HZ[message_id]
            result = (
                MAV_RESULT_ACCEPTED if self.set_rate(message_id, default) else MAV_RESULT_DENIED
            )
        elif us > 0.0 and self.set_rate(message_id, 1e6 / us):
            result = MAV_RESULT_ACCEPTED
        else:
            result = MAV_RESULT_DENIED  # faster than MAX_STREAM_RATE_HZ, or negative
        gcs = self.host.gcs
        if gcs is not None:
            if result == MAV_RESULT_ACCEPTED and message_id == MSG_ID_SYS_STATUS:
                gcs.rates.set_interval(id_param, us)
            link = self.host.config.link
            own = msg.target.component_id == link.component_id
            sender = self.daemon if own else self.autopilot
            gcs.send(CommandAck(sender, msg.source, msg.command, result), sender)
        return True


def _heading_deg(x: FloatArray) -> float:
    """Yaw as a heading: degrees clockwise from north, [0, 360) (model psi is CCW from x)."""
    return (-math.degrees(float(x[PSI]))) % 360.0


_MESSAGE_IDS: dict[type, int] = {
    GlobalPosition: MSG_ID_GLOBAL_POSITION_INT,
    HomePosition: MSG_ID_HOME_POSITION,
    GlobalOrigin: MSG_ID_GPS_GLOBAL_ORIGIN,
    ExtendedSysState: MSG_ID_EXTENDED_SYS_STATE,
    VfrHud: MSG_ID_VFR_HUD,
    SystemHealth: MSG_ID_SYS_STATUS,
    CurrentMode: MSG_ID_CURRENT_MODE,
    AvailableMode: MSG_ID_AVAILABLE_MODES,
}

__all__ = ["GCS_STREAM_RATES_HZ", "REQUESTABLE", "GcsMap", "MapHost"]
