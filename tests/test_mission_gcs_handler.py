"""The daemon seam: MissionGcsHandler behind a fake DaemonPort (no sockets)."""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from offboard.config import Config, MissionConfig
from offboard.daemon.gcs import MissionGcsHandler
from offboard.daemon.seams import TickView
from offboard.mavlink.codec import Encoder, decode_message
from offboard.mavlink.messages import Peer
from offboard.mission.files import load_items

MISSIONS = Path(__file__).resolve().parents[1] / "config" / "missions"


class FakeGcs:
    """Collects what the handler sends, decoded again as a ground station would see it."""

    def __init__(self) -> None:
        self._encoder = Encoder(1, 191)
        self._parser = mavlink2.MAVLink(None)
        self.sent: list[Any] = []

    def send(self, value: Any, sender: Peer | None = None) -> bool:
        self.sent.extend(self._parser.parse_buffer(self._encoder.pack(value, sender)) or [])
        return True

    def of(self, kind: str) -> list[Any]:
        return [m for m in self.sent if m.get_type() == kind]


class FakePort:
    def __init__(self) -> None:
        self.gcs = FakeGcs()
        self.flight_time_s: float | None = None
        self.latest_state: np.ndarray | None = None
        self.arm_requests: list[bool] = []
        self.texts: list[str] = []

    def mission_landed(self) -> None:
        self.landed = True

    def request_arm(self, arm: bool) -> None:
        self.arm_requests.append(arm)

    def status_text(self, severity: int, text: str) -> None:
        self.texts.append(text)


GCS = mavlink2.MAVLink(None, 255, 190)


def incoming(msg: Any) -> Any:
    (decoded,) = mavlink2.MAVLink(None).parse_buffer(msg.pack(GCS))
    return decode_message(decoded)


def handler(tmp_path: Path) -> tuple[Any, FakePort]:
    config = Config().replace(
        mission=replace(MissionConfig(), storage_path=str(tmp_path / "m.json"))
    )
    port = FakePort()
    return MissionGcsHandler(port, config), port


def test_arm_is_forwarded_and_acknowledged(tmp_path: Path) -> None:
    gcs_handler, port = handler(tmp_path)
    arm = GCS.command_long_encode(1, 191, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    gcs_handler.on_gcs_message(incoming(arm), 0.0)
    assert port.arm_requests == [True]
    (ack,) = port.gcs.of("COMMAND_ACK")
    assert (ack.command, ack.result, ack.target_system) == (400, 0, 255)


def test_unknown_commands_are_unsupported_not_ignored(tmp_path: Path) -> None:
    gcs_handler, port = handler(tmp_path)
    request = GCS.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
    gcs_handler.on_gcs_message(incoming(request), 0.0)
    (ack,) = port.gcs.of("COMMAND_ACK")
    assert ack.result == mavlink2.MAV_RESULT_UNSUPPORTED
    assert ack.get_srcComponent() == 1


def test_requests_for_the_autopilot_id_are_answered_as_it(tmp_path: Path) -> None:
    gcs_handler, port = handler(tmp_path)
    gcs_handler.on_gcs_message(incoming(GCS.mission_count_encode(1, 1, 4, 0)), 0.0)
    (request,) = port.gcs.of("MISSION_REQUEST_INT")
    assert request.get_srcComponent() == 1
    assert request.seq == 0
    foreign = GCS.mission_request_list_encode(1, 154, 0)  # another component: not ours
    port.gcs.sent.clear()
    gcs_handler.on_gcs_message(incoming(foreign), 0.1)
    assert port.gcs.of("MISSION_COUNT") == []


def test_the_mission_takes_over_the_reference_once_started(tmp_path: Path) -> None:
    gcs_handler, port = handler(tmp_path)
    state = np.zeros(12)
    state[4] = 10.0
    view = TickView(t_s=1.0, now_s=1.0, state=state, commanding=True, armed=True)
    assert gcs_handler.on_tick(view) is None
    gcs_handler.on_gcs_message(incoming(GCS.mission_count_encode(1, 191, 4, 0)), 1.0)
    for raw in load_items(MISSIONS / "square.yaml"):
        item = GCS.mission_item_int_encode(
            1, 191, raw.seq, raw.frame, raw.command, 0, 1,
            raw.param1, raw.param2, raw.param3, raw.param4, raw.x, raw.y, raw.z, 0,
        )  # fmt: skip
        gcs_handler.on_gcs_message(incoming(item), 1.0)
    assert port.gcs.of("MISSION_ACK")[-1].type == mavlink2.MAV_MISSION_ACCEPTED
    port.flight_time_s, port.latest_state = 1.0, state
    start = GCS.command_long_encode(1, 191, 300, 0, 0, 0, 0, 0, 0, 0, 0)
    gcs_handler.on_gcs_message(incoming(start), 1.0)
    assert port.gcs.of("COMMAND_ACK")[-1].result == mavlink2.MAV_RESULT_ACCEPTED
    source = gcs_handler.on_tick(replace(view, t_s=1.05))
    assert source is not None
    rows = source.preview(1.05, 0.05, 70)
    assert rows.shape == (70, 6)
    assert rows[-1, 0] > rows[0, 0]  # heading north to the first corner


def test_command_acks_are_logged_by_name(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    gcs_handler, _ = handler(tmp_path)
    caplog.set_level(logging.INFO, logger="offboard.daemon.mission_endpoint")
    arm = GCS.command_long_encode(1, 191, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    gcs_handler.on_gcs_message(incoming(arm), 0.0)
    unknown = GCS.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
    gcs_handler.on_gcs_message(incoming(unknown), 0.0)
    acks = [r.fields for r in caplog.records if r.getMessage() == "command ack"]  # type: ignore[attr-defined]
    assert acks == [
        {
            "command": "MAV_CMD_COMPONENT_ARM_DISARM",
            "result": "MAV_RESULT_ACCEPTED",
            "to_system": 255,
            "to_component": 190,
        },
        {
            "command": "MAV_CMD_512",
            "result": "MAV_RESULT_UNSUPPORTED",
            "to_system": 255,
            "to_component": 190,
        },
    ]
