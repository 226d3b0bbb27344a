"""Mission files as a user meets them: a malformed line named with its number and the count
expected, a junk file told it is not a mission file, a download printed at the precision the
wire carries (and read back to the same items), a geofence refusal that fits its STATUSTEXT."""

from __future__ import annotations

import math
import struct
from dataclasses import replace
from decimal import Decimal
from pathlib import Path

import pytest

from offboard.config import Config
from offboard.core.mission import items as it
from offboard.core.mission.items import SpeedLimits, decode_item
from offboard.core.mission.persistence import MemoryMissionStore
from offboard.core.mission.protocol import rejection_text
from offboard.core.mission.service import MissionService
from offboard.core.mission.validate import Geofence, check_geofence
from offboard.errors import MissionError
from offboard.mavlink.messages.enums import STATUSTEXT_MAX_CHARS
from offboard.mavlink.messages.mission import AckOut, CountIn, ItemIn, Peer, StatusTextOut
from offboard.mission.files import (
    WPL_COLUMNS,
    MissionFileError,
    fixed_point_text,
    float32_text,
    load_items,
    wpl_text,
)

MISSIONS = Path(__file__).resolve().parents[1] / "config" / "missions"
GCS = Peer(255, 190)


def f32(value: float) -> float:
    result: float = struct.unpack("<f", struct.pack("<f", value))[0]
    return result


def write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def test_a_short_waypoint_line_is_named_with_its_number_and_the_count_expected(
    tmp_path: Path,
) -> None:
    lines = (MISSIONS / "square.waypoints").read_text(encoding="utf-8").splitlines()
    broken = lines[2].split("\t")[:10]  # the third line, two values short
    lines[2] = "\t".join(broken)
    path = write(tmp_path, "short.waypoints", "\n".join(lines) + "\n")
    with pytest.raises(MissionFileError) as err:
        load_items(path)
    assert str(err.value).startswith(f"{path} line 3: 10 values, expected 12 (seq current")
    assert " ".join(WPL_COLUMNS) in str(err.value)


def test_a_non_number_in_a_waypoint_line_is_named_with_its_column(tmp_path: Path) -> None:
    text = "QGC WPL 110\n\n# a comment\n0\t0\t1\t16\t0\t0\t0\t0\tfive\t0\t-10\t1\n"
    path = write(tmp_path, "bad.waypoints", text)
    with pytest.raises(MissionFileError, match=r"line 4: x 'five' is not a number"):
        load_items(path)


@pytest.mark.parametrize(
    "junk",
    ["just some words\nand more\n", "- a\n- list\n", "key: [unclosed\n", "42\n"],
)
def test_a_junk_file_is_told_it_is_not_a_mission_file(tmp_path: Path, junk: str) -> None:
    path = write(tmp_path, "junk.txt", junk)
    with pytest.raises(MissionFileError) as err:
        load_items(path)
    text = str(err.value)
    assert "not a mission file" in text
    assert "QGC WPL 110" in text
    assert "expected a mapping" not in text


def test_a_binary_file_is_not_a_mission_file(tmp_path: Path) -> None:
    path = write(tmp_path, "photo.jpg", b"\xff\xd8\xff\xe0\x00\x10JFIF\x00\xff")
    with pytest.raises(MissionFileError, match="not a mission file"):
        load_items(path)


def test_a_yaml_mapping_without_items_says_what_it_needs(tmp_path: Path) -> None:
    path = write(tmp_path, "m.yaml", "frame: local_ned\n")
    with pytest.raises(MissionFileError, match="needs an 'items' list"):
        load_items(path)


@pytest.mark.parametrize(
    "value", [0.2, 0.3, 1.0, -10.0, 1e-7, 2.5e-5, 123456.789, 1e15, 3.4e38, -2.5e-38]
)
def test_float32_text_is_the_shortest_decimal_of_the_same_float32(value: float) -> None:
    wire = f32(value)
    text = float32_text(wire)
    assert f32(float(text)) == wire
    digits = len(Decimal(text).normalize().as_tuple().digits)
    assert digits == 1 or f32(float(f"{wire:.{digits - 1}g}")) != wire


def test_float32_text_of_the_issue_value() -> None:
    assert float32_text(f32(0.2)) == "0.2"
    assert float32_text(math.nan) == "nan"


@pytest.mark.parametrize(
    ("value", "decimals", "text"),
    [(52500, 4, "5.25"), (-50000, 4, "-5"), (7, 4, "0.0007"), (-7, 7, "-0.0000007"),
     (473977420, 7, "47.397742"), (0, 7, "0")],
)  # fmt: skip
def test_fixed_point_text_is_exact(value: int, decimals: int, text: str) -> None:
    assert fixed_point_text(value, decimals) == text


def test_a_download_prints_wire_precision_and_reads_back_to_the_same_items(
    tmp_path: Path,
) -> None:
    items = [
        it.raw_waypoint(0, 5.25, -0.0001, -10.0, hold_s=0.2, acceptance_radius_m=0.3),
        it.raw_helix(1, (-2.0, 0.0, -10.0), 2.0, 0.2, 0.2, 31.4),
        it.RawItem(2, 6, 16, 0, 1, 0.0, 0.3, 0.0, math.nan, 473977420, 85455940, 12.1),
    ]
    wire = [
        replace(r, param1=f32(r.param1), param2=f32(r.param2), param3=f32(r.param3),
                param4=f32(r.param4), z=f32(r.z))
        for r in items
    ]  # fmt: skip
    text = wpl_text(wire)
    assert "0.20000000298023224" not in text
    assert "0.30000001192092896" not in text
    rows = [line.split("\t") for line in text.splitlines()[1:]]
    assert rows[0][4:12] == ["0.2", "0.3", "0", "nan", "5.25", "-0.0001", "-10", "1"]
    assert rows[1][4:8] == ["2", "0.2", "0.2", "31.4"]
    assert rows[2][8:11] == ["47.397742", "8.545594", "12.1"]
    back = load_items(write(tmp_path, "down.waypoints", text))
    assert len(back) == len(wire)
    assert all(
        a.same_content(b) and (a.x, a.y) == (b.x, b.y) for a, b in zip(back, wire, strict=True)
    )


def test_a_geofence_refusal_reaches_the_gcs_whole() -> None:
    service = MissionService(Config(), 0.0, MemoryMissionStore())
    far = [it.raw_helix(0, (-2.0, 0.0, -10.0), 500.0, 0.2, 0.0, 5.0)]
    out = list(service.handle(CountIn(GCS, 1), 0.0))
    out += service.handle(ItemIn(GCS, far[0]), 0.0)
    assert [o.result for o in out if isinstance(o, AckOut)][-1] == it.MISSION_INVALID_PARAM5_X
    (text,) = [o.text for o in out if isinstance(o, StatusTextOut)]
    assert text == "Rejected item 0: helix 502 m out > fence 200 m"


@pytest.mark.parametrize(
    ("north_m", "altitude_m", "reason"),
    [(250.0, 10.0, "250 m from origin > fence 200 m"),
     (0.0, 130.25, "altitude 130.2 m > fence 120 m"),
     (0.0, -5.0, "altitude -5 m < fence -1 m")],
)  # fmt: skip
def test_a_waypoint_outside_the_fence_is_refused_whole(
    north_m: float, altitude_m: float, reason: str
) -> None:
    service = MissionService(Config(), 0.0, MemoryMissionStore())
    item = it.raw_waypoint(0, north_m, 0.0, -altitude_m)
    out = list(service.handle(CountIn(GCS, 1), 0.0)) + service.handle(ItemIn(GCS, item), 0.0)
    (text,) = [o.text for o in out if isinstance(o, StatusTextOut)]
    assert text == f"Rejected item 0: {reason}"


def test_the_longest_refusals_fit_a_statustext_whole() -> None:
    fence = Geofence(radius_m=9_999.9, min_altitude_m=-999.9, max_altitude_m=9_999.9)
    limits = SpeedLimits(5.0, 2.0)
    worst = [  # the item number, the distances and the fence at their longest texts
        it.raw_helix(65534, (-9_999.9, 0.0, -10.0), 9_999.9, 0.2, 0.0, 5.0),
        it.raw_helix(65534, (-214_748.0, -214_748.0, -10.0), 1.0, 0.2, 0.0, 5.0),
        it.raw_waypoint(65534, 214_748.0, 214_748.0, -10.0),
        it.raw_waypoint(65534, 0.0, 0.0, -1.0e7),
        it.raw_waypoint(65534, 0.0, 0.0, 9_999.0),
    ]
    for raw in worst:
        with pytest.raises(MissionError) as err:
            check_geofence([decode_item(raw, limits)], fence, (0.0, 0.0, 0.0))
        text = rejection_text(err.value).text
        assert len(text) <= STATUSTEXT_MAX_CHARS
        assert text.endswith(str(err.value)), text  # the whole reason, never cut
        assert str(err.value).startswith("item 65534: ")
