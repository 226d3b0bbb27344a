"""What the daemon tells ground stations about where the vehicle is and what it does.

Position on the map (GLOBAL_POSITION_INT, HOME_POSITION, GPS_GLOBAL_ORIGIN), flight state
(EXTENDED_SYS_STATE, VFR_HUD), the daemon's health (SYS_STATUS) and its modes
(AVAILABLE_MODES, CURRENT_MODE). Values are in SI units and degrees; the codec scales them to
the wire's integers. Each names its ``source``: the component it speaks for.
"""

from __future__ import annotations

from dataclasses import dataclass

from offboard.mavlink.messages.peer import Peer

MSG_ID_GPS_GLOBAL_ORIGIN = 49
MSG_ID_GLOBAL_POSITION_INT = 33
MSG_ID_VFR_HUD = 74
MSG_ID_BATTERY_STATUS = 147
MSG_ID_HOME_POSITION = 242
MSG_ID_EXTENDED_SYS_STATE = 245
MSG_ID_AVAILABLE_MODES = 435
MSG_ID_CURRENT_MODE = 436
MODE_NAME_CHARS = 35
"""AVAILABLE_MODES.mode_name holds at most this many characters (with its terminator)."""


@dataclass(frozen=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT (#33).

    Attributes:
        source: the component it speaks for.
        time_boot_ms: the vehicle's stamp of the state, ms.
        lat_deg, lon_deg: WGS-84 position, degrees.
        alt_m: altitude above mean sea level, m.
        relative_alt_m: height above home, m.
        velocity_ned_m_s: ground velocity north, east, down, m/s.
        heading_deg: yaw, degrees clockwise from north in [0, 360), or None (unknown).
    """

    source: Peer
    time_boot_ms: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    relative_alt_m: float
    velocity_ned_m_s: tuple[float, float, float]
    heading_deg: float | None


@dataclass(frozen=True)
class HomePosition:
    """HOME_POSITION (#242): where the vehicle took off (or the origin before that).

    Attributes:
        source: the component it speaks for.
        lat_deg, lon_deg: WGS-84 position, degrees.
        alt_m: altitude above mean sea level, m.
        local_ned_m: the same point in the local NED frame, m.
        time_usec: when it was set (the vehicle's clock), us.
    """

    source: Peer
    lat_deg: float
    lon_deg: float
    alt_m: float
    local_ned_m: tuple[float, float, float]
    time_usec: int


@dataclass(frozen=True)
class GlobalOrigin:
    """GPS_GLOBAL_ORIGIN (#49): the local NED frame's origin.

    Attributes:
        source: the component it speaks for.
        lat_deg, lon_deg: WGS-84 position, degrees.
        alt_m: altitude above mean sea level, m.
        time_usec: stamp, us (0: unknown).
    """

    source: Peer
    lat_deg: float
    lon_deg: float
    alt_m: float
    time_usec: int


@dataclass(frozen=True)
class ExtendedSysState:
    """EXTENDED_SYS_STATE (#245): MAV_VTOL_STATE and MAV_LANDED_STATE."""

    source: Peer
    vtol_state: int
    landed_state: int


@dataclass(frozen=True)
class VfrHud:
    """VFR_HUD (#74).

    Attributes:
        source: the component it speaks for.
        airspeed_m_s: airspeed, m/s (the ground speed: no air data).
        groundspeed_m_s: horizontal speed over ground, m/s.
        heading_deg: heading, degrees clockwise from north, 0..359.
        throttle_pct: thrust commanded as a percentage of the motors' maximum, 0..100.
        alt_m: altitude above mean sea level, m.
        climb_m_s: climb rate (up positive), m/s.
    """

    source: Peer
    airspeed_m_s: float
    groundspeed_m_s: float
    heading_deg: int
    throttle_pct: int
    alt_m: float
    climb_m_s: float


@dataclass(frozen=True)
class SystemHealth:
    """SYS_STATUS (#1) as the daemon sends it: MAV_SYS_STATUS_SENSOR bits of what it has.

    Attributes:
        source: the component it speaks for.
        present, enabled, healthy: MAV_SYS_STATUS_SENSOR bit sets.
        load_permille: processor load, 0..1000 (0: not measured).
        errors_comm: vehicle messages refused as invalid (at most 65535 on the wire).
    """

    source: Peer
    present: int
    enabled: int
    healthy: int
    load_permille: int
    errors_comm: int


@dataclass(frozen=True)
class AvailableMode:
    """AVAILABLE_MODES (#435): one mode of ``number_modes``, ``mode_index`` 1-based.

    Attributes:
        source: the component whose mode it is.
        number_modes: how many modes there are.
        mode_index: this one's index, 1..number_modes.
        standard_mode: MAV_STANDARD_MODE (0: not a standard mode).
        custom_mode: the HEARTBEAT custom_mode of the mode.
        properties: MAV_MODE_PROPERTY bits.
        mode_name: name of a non-standard mode (empty for a standard one), <= 34 characters.
    """

    source: Peer
    number_modes: int
    mode_index: int
    standard_mode: int
    custom_mode: int
    properties: int
    mode_name: str


@dataclass(frozen=True)
class CurrentMode:
    """CURRENT_MODE (#436).

    Attributes:
        source: the component whose mode it is.
        standard_mode: MAV_STANDARD_MODE (0: not a standard mode).
        custom_mode: the HEARTBEAT custom_mode.
        intended_custom_mode: the mode asked for, if the vehicle is not in it (0: none).
    """

    source: Peer
    standard_mode: int
    custom_mode: int
    intended_custom_mode: int


MapMessage = (
    GlobalPosition
    | HomePosition
    | GlobalOrigin
    | ExtendedSysState
    | VfrHud
    | SystemHealth
    | AvailableMode
    | CurrentMode
)
"""What the daemon's map and mode streams send."""

__all__ = [
    "MODE_NAME_CHARS",
    "MSG_ID_AVAILABLE_MODES",
    "MSG_ID_BATTERY_STATUS",
    "MSG_ID_CURRENT_MODE",
    "MSG_ID_EXTENDED_SYS_STATE",
    "MSG_ID_GLOBAL_POSITION_INT",
    "MSG_ID_GPS_GLOBAL_ORIGIN",
    "MSG_ID_HOME_POSITION",
    "MSG_ID_VFR_HUD",
    "AvailableMode",
    "CurrentMode",
    "ExtendedSysState",
    "GlobalOrigin",
    "GlobalPosition",
    "HomePosition",
    "MapMessage",
    "SystemHealth",
    "VfrHud",
]
