"""The map and mode messages on the wire, and :class:`GcsMap` against a scripted daemon: what
pymavlink (common and development dialects) reads back, the stream rates, home, requests,
the relayed BATTERY_STATUS and the relayed vehicle HEARTBEAT."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common, development

from offboard.config import Config
from offboard.config.schema import MissionConfig
from offboard.core.control.base import ControlStatus
from offboard.core.model import PSI, XD, YD, ZD, X, Y, Z
from offboard.core.session.modes import SessionState
from offboard.core.session.standard_modes import heartbeat_custom_mode
from offboard.core.state import CompleteState
from offboard.daemon.gcs_map import GCS_STREAM_RATES_HZ, GcsMap
from offboard.daemon.links import FORWARDED_TO_GCS, GcsLink
from offboard.daemon.stream_rates import StreamRates
from offboard.errors import LinkError
from offboard.mavlink.codec import Encodable, Encoder, raw_frame
from offboard.mavlink.messages import CommandAck, CommandLong, Peer
from offboard.mavlink.messages.enums import MSG_ID_SYS_STATUS
from offboard.mavlink.messages.map import (
    MSG_ID_AVAILABLE_MODES,
    MSG_ID_BATTERY_STATUS,
    MSG_ID_CURRENT_MODE,
    MSG_ID_EXTENDED_SYS_STATE,
    MSG_ID_GLOBAL_POSITION_INT,
    MSG_ID_VFR_HUD,
    AvailableMode,
    CurrentMode,
    GlobalPosition,
    HomePosition,
    SystemHealth,
    VfrHud,
)

AUTOPILOT = Peer(1, 1)
GCS = Peer(245, 190)
ORIGIN = {"home_latitude_deg": 47.397742, "home_longitude_deg": 8.545594, "home_altitude_m": 488.0}


def _decode(frame: bytes, dialect: Any = common) -> Any:
    parser = dialect.MAVLink(None)
    msgs = parser.parse_buffer(frame)
    assert msgs is not None
    assert len(msgs) == 1
    return msgs[0]


def test_global_position_int_scales_to_the_wire() -> None:
    value = GlobalPosition(AUTOPILOT, 1234, 47.3977421, 8.5455939, 490.25, 2.25,
                           (1.5, -0.25, -0.5), 359.996)  # fmt: skip
    m = _decode(Encoder(1, 191).pack(value))
    assert (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)
    assert (m.time_boot_ms, m.lat, m.lon) == (1234, 473977421, 85455939)
    assert (m.alt, m.relative_alt, m.vx, m.vy, m.vz) == (490250, 2250, 150, -25, -50)
    assert m.hdg == 0  # 359.996 deg rounds to 36000 cdeg = 0


def test_sys_status_carries_the_health_bits() -> None:
    m = _decode(Encoder(1, 191).pack(SystemHealth(Peer(1, 191), 7, 3, 1, 0, 70000)))
    assert (m.onboard_control_sensors_present, m.onboard_control_sensors_enabled) == (7, 3)
    assert (m.onboard_control_sensors_health, m.errors_comm) == (1, 65535)
    assert (m.voltage_battery, m.current_battery, m.battery_remaining) == (65535, -1, -1)


def test_available_and_current_mode_decode_with_the_development_dialect() -> None:
    encoder = Encoder(1, 191)
    mode = AvailableMode(AUTOPILOT, 12, 5, 0, heartbeat_custom_mode(SessionState.STANDBY), 2,
                         "Standby")  # fmt: skip
    m = _decode(encoder.pack(mode), development)
    assert m.get_type() == "AVAILABLE_MODES"
    assert (m.number_modes, m.mode_index, m.standard_mode, m.properties) == (12, 5, 0, 2)
    assert m.custom_mode == heartbeat_custom_mode(SessionState.STANDBY)
    assert m.mode_name == "Standby"
    hold = heartbeat_custom_mode(SessionState.HOLD)
    c = _decode(encoder.pack(CurrentMode(AUTOPILOT, 1, hold, 0)), development)
    assert (c.get_type(), c.standard_mode, c.custom_mode, c.intended_custom_mode) == (
        "CURRENT_MODE", 1, hold, 0,
    )  # fmt: skip
    assert (c.get_srcSystem(), c.get_srcComponent()) == (1, 1)


# ---------------------------------------------------------------------------- GcsMap
class _Link:
    """What GcsMap sends, decoded (the GCS link's ``send`` and ``rejected``)."""

    def __init__(self) -> None:
        self.sent: list[Encodable] = []
        self.rejected = 0
        self.rates = StreamRates()

    def send(self, value: Encodable, sender: Peer | None = None) -> bool:
        self.sent.append(value)
        return True

    def of(self, kind: type) -> list[Any]:
        return [v for v in self.sent if isinstance(v, kind)]


@dataclass
class _Session:
    state: SessionState = SessionState.STANDBY
    armed: bool = False


@dataclass
class _Vehicle:
    rejected: int = 3


@dataclass
class _Host:
    config: Config
    link: _Link = field(default_factory=_Link)
    vehicle: _Vehicle = field(default_factory=_Vehicle)
    session: _Session = field(default_factory=_Session)
    latest: CompleteState | None = None
    heartbeat_s: float | None = 0.0
    commanding: bool = False
    throttle: float | None = None
    rung: ControlStatus = ControlStatus.OPTIMAL
    stale_after_s: float = 0.15

    @property
    def gcs(self) -> Any:
        return self.link


def _state(north: float, east: float, up: float, yaw_deg: float = 0.0) -> CompleteState:
    x = np.zeros(12)
    x[X], x[Y], x[Z], x[PSI] = north, -east, up, np.radians(-yaw_deg)
    x[XD], x[YD], x[ZD] = 3.0, -4.0, 0.5
    return CompleteState(5000, x, 0, 0, 0.0)


def _map(origin: bool = True) -> tuple[GcsMap, _Host]:
    mission = MissionConfig(**ORIGIN) if origin else MissionConfig()
    host = _Host(Config().replace(mission=mission))
    return GcsMap(host, lambda: 0.0), host  # type: ignore[arg-type]


def test_the_streams_run_at_their_rates() -> None:
    gmap, host = _map()
    host.latest = _state(0.0, 0.0, 0.0)
    for i in range(101):  # 10 s at 10 Hz polls
        gmap.poll(i * 0.1)
    counts = gmap.sent
    assert counts[MSG_ID_GLOBAL_POSITION_INT] == 51  # 5 Hz
    for message_id, rate in GCS_STREAM_RATES_HZ.items():
        if rate == 1.0:
            assert counts[message_id] == 11, message_id
    assert gmap.next_due_s == pytest.approx(10.2)


def test_set_rate_changes_a_stream_and_refuses_what_is_not_ours() -> None:
    gmap, host = _map()
    host.latest = _state(0.0, 0.0, 0.0)
    assert gmap.set_rate(MSG_ID_GLOBAL_POSITION_INT, 0.0)
    assert gmap.interval_us(MSG_ID_GLOBAL_POSITION_INT) == -1
    assert not gmap.set_rate(30, 10.0)  # ATTITUDE: the vehicle's, relayed
    assert not gmap.set_rate(MSG_ID_CURRENT_MODE, 1000.0)
    assert gmap.interval_us(MSG_ID_CURRENT_MODE) == 1_000_000
    for i in range(20):
        gmap.poll(i * 0.1)
    assert gmap.sent[MSG_ID_GLOBAL_POSITION_INT] == 0


def test_position_heading_speed_and_home_where_it_armed() -> None:
    gmap, host = _map()
    host.latest = _state(10.0, -20.0, 0.0, yaw_deg=90.0)
    gmap.poll(0.0)
    assert [h.local_ned_m for h in host.link.of(HomePosition)] == [(0.0, 0.0, 0.0)]  # origin
    host.session.armed = True  # arms there: home moves to it
    host.link.sent.clear()
    gmap.poll(1.0)
    (h,) = host.link.of(HomePosition)
    assert h.local_ned_m == (10.0, -20.0, -0.0)
    host.latest = _state(10.0, -20.0, 5.0, yaw_deg=90.0)
    host.link.sent.clear()
    gmap.poll(2.0)
    (p,) = host.link.of(GlobalPosition)
    assert p.relative_alt_m == pytest.approx(5.0)
    assert p.alt_m == pytest.approx(493.0)
    assert p.heading_deg == pytest.approx(90.0)
    assert p.velocity_ned_m_s == pytest.approx((3.0, 4.0, -0.5))
    (hud,) = host.link.of(VfrHud)
    assert (hud.groundspeed_m_s, hud.heading_deg, hud.climb_m_s) == (5.0, 90, 0.5)


def test_without_an_origin_nothing_global_is_sent() -> None:
    gmap, host = _map(origin=False)
    host.latest = _state(1.0, 2.0, 3.0)
    gmap.poll(0.0)
    names = {type(v).__name__ for v in host.link.sent}
    assert names == {"CurrentMode", "ExtendedSysState", "SystemHealth"}


def test_current_mode_goes_out_at_once_on_a_change() -> None:
    gmap, host = _map()
    gmap.poll(0.0)
    host.link.sent.clear()
    host.session.state = SessionState.HOLD
    gmap.poll(0.01)
    (mode,) = host.link.of(CurrentMode)
    assert (mode.standard_mode, mode.custom_mode) == (1, heartbeat_custom_mode(SessionState.HOLD))


def _request(message_id: float, param2: float = 0.0, component: int = 1) -> CommandLong:
    params = (message_id, param2, 0.0, 0.0, 0.0, 0.0, 0.0)
    return CommandLong(GCS, Peer(1, component), 512, params, 0)


def test_request_message_is_acked_then_answered() -> None:
    gmap, host = _map()
    assert gmap.on_gcs(_request(MSG_ID_AVAILABLE_MODES))
    ack, *modes = host.link.sent
    assert isinstance(ack, CommandAck)
    assert (ack.command, ack.result, ack.source, ack.target) == (512, 0, AUTOPILOT, GCS)
    assert [m.mode_index for m in modes] == list(range(1, 13))
    assert {m.standard_mode for m in modes if not m.properties} == {1, 6, 7, 8}
    host.link.sent.clear()
    assert gmap.on_gcs(_request(MSG_ID_AVAILABLE_MODES, 2.0))
    assert [m.mode_index for m in host.link.of(AvailableMode)] == [2]
    host.link.sent.clear()
    assert gmap.on_gcs(_request(MSG_ID_AVAILABLE_MODES, 13.0))  # no such index
    assert [a.result for a in host.link.of(CommandAck)] == [1]  # TEMPORARILY_REJECTED
    assert not host.link.of(AvailableMode)


def test_requests_that_are_not_ours_are_left_alone() -> None:
    gmap, host = _map()
    assert not gmap.on_gcs(_request(148.0))  # AUTOPILOT_VERSION: the identity's
    assert not gmap.on_gcs(_request(float("nan")))
    assert not gmap.on_gcs(_request(33.5))
    assert not gmap.on_gcs(_request(33.0, component=42))  # another component
    assert host.link.sent == []


def _interval(message_id: float, interval_us: float) -> CommandLong:
    return CommandLong(GCS, Peer(1, 1), 511, (message_id, interval_us, 0, 0, 0, 0, 0), 0)


def test_set_message_interval_sets_the_generated_streams() -> None:
    gmap, host = _map()
    host.latest = _state(0.0, 0.0, 0.0)
    assert gmap.on_gcs(_interval(MSG_ID_GLOBAL_POSITION_INT, 1e6))  # 1 Hz
    assert gmap.on_gcs(_interval(MSG_ID_VFR_HUD, -1))  # stopped
    assert gmap.on_gcs(_interval(MSG_ID_EXTENDED_SYS_STATE, 1000.0))  # 1 kHz: refused
    assert gmap.on_gcs(_interval(MSG_ID_SYS_STATUS, 5e5))  # ours and the relayed one
    assert [a.result for a in host.link.of(CommandAck)] == [0, 0, 2, 0]
    assert not gmap.on_gcs(_interval(30, 1e5))  # ATTITUDE: the relay's limiter
    assert host.link.rates.interval_us(MSG_ID_SYS_STATUS) == 5e5
    host.link.sent.clear()
    for i in range(101):  # 10 s at 10 Hz polls
        gmap.poll(i * 0.1)
    assert gmap.sent[MSG_ID_GLOBAL_POSITION_INT] == 11
    assert gmap.sent[MSG_ID_VFR_HUD] == 0
    assert gmap.sent[MSG_ID_EXTENDED_SYS_STATE] == 11  # unchanged, 1 Hz
    assert gmap.sent[MSG_ID_SYS_STATUS] == 21
    assert gmap.on_gcs(_interval(MSG_ID_VFR_HUD, 0))  # back to the default
    assert gmap.interval_us(MSG_ID_VFR_HUD) == 1_000_000


def test_a_position_request_without_an_origin_is_denied() -> None:
    gmap, host = _map(origin=False)
    host.latest = _state(0.0, 0.0, 0.0)
    assert gmap.on_gcs(_request(MSG_ID_GLOBAL_POSITION_INT))
    assert [a.result for a in host.link.of(CommandAck)] == [2]  # DENIED


def test_get_home_position_is_answered() -> None:
    gmap, host = _map()
    command = CommandLong(GCS, Peer(1, 1), 410, (0.0,) * 7, 0)
    assert gmap.on_gcs(command)
    assert [type(v).__name__ for v in host.link.sent] == ["CommandAck", "HomePosition"]


# ---------------------------------------------------------------------------- relay
class _Endpoint:
    """An endpoint with one peer that keeps what it sends."""

    def __init__(self) -> None:
        self.peers = {("127.0.0.1", 1): 0.0}
        self.encoder = Encoder(1, 191)
        self.frames: list[bytes] = []

    def send(self, value: Encodable, sender: Peer | None = None) -> bool:
        self.frames.append(self.encoder.pack(value, sender))
        return True

    def send_bytes(self, data: bytes) -> bool:
        self.frames.append(data)
        return True


def _vehicle_frame(msg: Any) -> Any:
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    data = msg.pack(mav)
    return raw_frame(_decode(data))


def test_the_vehicles_battery_status_is_relayed_unchanged() -> None:
    assert MSG_ID_BATTERY_STATUS in FORWARDED_TO_GCS
    endpoint = _Endpoint()
    link = GcsLink(endpoint, 1)  # type: ignore[arg-type]
    battery = common.MAVLink_battery_status_message(
        0, 1, 1, 2500, [16000, 65535, 65535, 65535, 65535, 65535, 65535, 65535, 65535, 65535],
        -100, 1200, -1, 87,
    )  # fmt: skip
    frame = _vehicle_frame(battery)
    assert link.relay(frame)
    assert endpoint.frames == [frame.data]
    m = _decode(endpoint.frames[0])
    assert (m.get_type(), m.battery_remaining, m.voltages[0]) == ("BATTERY_STATUS", 87, 16000)


def test_the_vehicles_heartbeat_is_relayed_without_the_custom_mode_flag() -> None:
    # MAVSDK reads the flight mode from every HEARTBEAT with the flag: only the daemon's has it
    endpoint = _Endpoint()
    link = GcsLink(endpoint, 1)  # type: ignore[arg-type]
    beat = common.MAVLink_heartbeat_message(2, 0, 1 | 128, 1, 4, 3)
    assert link.relay(_vehicle_frame(beat))
    m = _decode(endpoint.frames[0])
    assert (m.get_srcSystem(), m.get_srcComponent(), m.type, m.autopilot) == (1, 1, 2, 0)
    assert (m.base_mode, m.custom_mode, m.system_status) == (128, 1, 4)


def test_a_late_first_poll_does_not_burst() -> None:
    gmap, host = _map()
    host.latest = _state(0.0, 0.0, 0.0)
    for i in range(11):  # a monotonic clock far from 0: one second at 10 Hz polls
        gmap.poll(5000.0 + i * 0.1)
    assert gmap.sent[MSG_ID_GLOBAL_POSITION_INT] == 6
    assert gmap.sent[MSG_ID_CURRENT_MODE] == 2  # the change (first poll), then 1 Hz


class _SigningLink(_Link):
    def send(self, value: Encodable, sender: Peer | None = None) -> bool:
        if isinstance(value, AvailableMode | CurrentMode):
            raise LinkError("cannot sign a hand-built frame")
        return super().send(value, sender)


def test_mode_frames_on_a_signed_link_are_skipped_not_fatal() -> None:
    gmap, host = _map()
    host.link = _SigningLink()
    gmap.poll(0.0)
    assert gmap.unsendable == 1
    (health,) = host.link.of(SystemHealth)
    assert health.errors_comm == 3  # the vehicle link's refused messages
