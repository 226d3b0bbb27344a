"""The flight log: NED/FRD columns with units, its latency column, and the readers' round trip."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard.core.frames import body_rates_from_euler_rates
from offboard.core.model import PHI, PHID, PSI, PSID, THETA, THETAD, XD, YD, ZD, X, Y, Z
from offboard.io.flightlog import (
    COLUMNS,
    FlightLog,
    FlightLogError,
    column,
    model_reference,
    model_state,
    motor_speeds,
    read_flight_log,
)

HOVER = np.full(4, 192.77)


def write_one(path: Path, state: np.ndarray, reference: np.ndarray, **kwargs: object) -> None:
    log = FlightLog(path)
    fields: dict[str, object] = {
        "t_s": 1.25,
        "stamp_ms": 1250,
        "monotonic_s": 100.5,
        "verdict": "command",
        "status": "optimal",
        "state": state,
        "reference": reference,
        "u_rad_s": HOVER,
        "solve_time_s": 2e-5,
        "slack": 0.0,
        "iterations": 4,
        "state_age_s": 0.012,
    }
    fields.update(kwargs)
    log.write(**fields)  # type: ignore[arg-type]
    log.close()


def rows_of(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def test_the_header_names_ned_frd_columns_with_units() -> None:
    assert COLUMNS[:6] == ("t_s", "stamp_ms", "monotonic_s", "session", "verdict", "rung")
    for name in (
        "north_m",
        "east_m",
        "down_m",
        "vn_m_s",
        "ve_m_s",
        "vd_m_s",
        "roll_deg",
        "pitch_deg",
        "yaw_deg",
        "p_frd_deg_s",
        "q_frd_deg_s",
        "r_frd_deg_s",
        "ref_north_m",
        "ref_east_m",
        "ref_down_m",
        "ref_yaw_deg",
        "motor1_rad_s",
        "motor4_rad_s",
        "command_latency_ms",
        "state_age_ms",
    ):
        assert name in COLUMNS
    assert not any(name in COLUMNS for name in ("x_m", "phi_rad", "latency_us", "status"))
    units = ("_s", "_ms", "_m", "_m_s", "_deg", "_deg_s", "_rad_s")
    unitless = {"session", "verdict", "rung", "slack", "iterations"}
    assert all(name.endswith(units) for name in COLUMNS if name not in unitless)


def test_a_model_frame_state_reads_in_ned_frd(tmp_path: Path) -> None:
    xi = np.zeros(12)
    xi[X], xi[Y], xi[Z] = 3.0, -5.0, 2.0  # 3 m north, 5 m east (model y is west), 2 m up
    xi[XD], xi[YD], xi[ZD] = 0.5, -1.0, 0.25  # moving north-east and climbing
    xi[THETA] = 0.1  # model theta > 0: nose down (it accelerates the vehicle north)
    xi[PSI] = 0.3  # model psi > 0: the nose turned counter-clockwise, towards west
    xi[THETAD], xi[PSID] = 0.2, 0.1
    reference = np.array([10.0, -4.0, 12.0, 0.0, 0.0, 7.0])  # yaw of a turning reference
    write_one(tmp_path / "f.csv", xi, reference, session="hold")
    (row,) = rows_of(tmp_path / "f.csv")
    assert float(row["north_m"]) == 3.0
    assert float(row["east_m"]) == 5.0
    assert float(row["down_m"]) == -2.0
    assert (float(row["vn_m_s"]), float(row["ve_m_s"]), float(row["vd_m_s"])) == (0.5, 1.0, -0.25)
    assert float(row["roll_deg"]) == 0.0
    # MAVLink pitch is nose up positive: the nose-down model theta of 0.1 rad reads -5.73 deg.
    assert float(row["pitch_deg"]) == pytest.approx(-math.degrees(0.1), abs=1e-4)
    assert float(row["pitch_deg"]) < 0.0
    assert float(row["yaw_deg"]) == pytest.approx(-math.degrees(0.3), abs=1e-4)  # west of north
    # FRD body rates from the Euler rates (ZYX, roll 0): p = phid - sin(theta) psid,
    # q = thetad, r = cos(theta) psid in FLU; FRD flips the signs of q and r.
    assert float(row["p_frd_deg_s"]) == pytest.approx(-math.degrees(math.sin(0.1) * 0.1), 1e-5)
    assert float(row["q_frd_deg_s"]) == pytest.approx(-math.degrees(0.2), abs=1e-4)
    assert float(row["r_frd_deg_s"]) == pytest.approx(-math.degrees(math.cos(0.1) * 0.1), 1e-5)
    assert float(row["ref_north_m"]) == 10.0
    assert float(row["ref_east_m"]) == 4.0
    assert float(row["ref_down_m"]) == -12.0
    assert float(row["ref_yaw_deg"]) == pytest.approx(-math.degrees(7.0), abs=1e-3)  # unwrapped
    assert row["session"] == "hold"
    assert row["verdict"] == "command"
    assert row["rung"] == "optimal"
    assert row["motor1_rad_s"] == "192.770"
    assert row["solve_ms"] == "0.0200"
    assert row["state_age_ms"] == "12.000"
    assert row["command_latency_ms"] == ""  # neither command_latency_s nor latency_us


def test_tilted_body_rates_go_through_the_kinematic_matrix(tmp_path: Path) -> None:
    xi = np.zeros(12)
    xi[Z] = 10.0
    xi[PHI], xi[THETA] = 0.2, 0.1
    xi[PHID], xi[THETAD], xi[PSID] = 0.05, -0.1, 0.5
    write_one(tmp_path / "f.csv", xi, np.zeros(6))
    (row,) = rows_of(tmp_path / "f.csv")
    p, q, r = body_rates_from_euler_rates(0.2, 0.1, xi[[PHID, THETAD, PSID]])
    assert abs(p - xi[PHID]) > 0.04  # tilted: body and Euler rates differ
    assert float(row["p_frd_deg_s"]) == pytest.approx(math.degrees(p), rel=1e-5)
    assert float(row["q_frd_deg_s"]) == pytest.approx(-math.degrees(q), rel=1e-5)
    assert float(row["r_frd_deg_s"]) == pytest.approx(-math.degrees(r), rel=1e-5)


def test_the_command_latency_column(tmp_path: Path) -> None:
    state, ref = np.zeros(12), np.zeros(6)
    log = FlightLog(tmp_path / "f.csv")
    common = {"solve_time_s": 0.0, "slack": 0.0, "iterations": 0}
    # What the new daemon passes: the arrival-to-send latency in s, or None.
    log.write(0.0, 0, 1.0, "command", "optimal", state, ref, HOVER, **common,
              command_latency_s=0.00125)  # fmt: skip
    log.write(0.05, 50, 1.05, "handover", "none", state, ref, None, **common,
              command_latency_s=None)  # fmt: skip
    # What today's daemon passes (deprecated): latency_us, which is the time since the state's
    # arrival when no command went out; only a row with a command keeps it, as a latency.
    log.write(0.1, 100, 1.1, "command", "optimal", state, ref, HOVER, **common, latency_us=250.0)
    log.write(0.1, 100, 1.1, "handover", "none", state, ref, None, **common, latency_us=9e4)
    # command_latency_s wins over latency_us.
    log.write(0.15, 150, 1.15, "command", "optimal", state, ref, HOVER, **common,
              latency_us=999.0, command_latency_s=0.0005)  # fmt: skip
    log.close()
    cells = [r["command_latency_ms"] for r in rows_of(tmp_path / "f.csv")]
    assert cells == ["1.2500", "", "0.2500", "", "0.5000"]


def test_a_name_with_a_comma_is_quoted_not_split(tmp_path: Path) -> None:
    write_one(tmp_path / "f.csv", np.zeros(12), np.zeros(6), session='odd, "name"')
    (row,) = rows_of(tmp_path / "f.csv")
    assert row["session"] == 'odd, "name"'
    assert list(row) == list(COLUMNS)


finite = st.floats(-100.0, 100.0)
angle = st.floats(-1.4, 1.4)  # away from the pitch singularity
rate = st.floats(-3.0, 3.0)


@settings(max_examples=100, deadline=None)
@given(
    st.lists(finite, min_size=6, max_size=6),
    angle,
    angle,
    st.floats(-3.1, 3.1),
    st.lists(rate, min_size=3, max_size=3),
    st.lists(finite, min_size=3, max_size=3),
    st.floats(-10.0, 10.0),
)
def test_readers_get_the_model_frame_back(
    tmp_path_factory: pytest.TempPathFactory,
    pos_vel: list[float],
    phi: float,
    theta: float,
    psi: float,
    rates: list[float],
    ref_xyz: list[float],
    ref_psi: float,
) -> None:
    xi = np.zeros(12)
    xi[[X, XD, Y, YD, Z, ZD]] = pos_vel
    xi[[PHI, THETA, PSI]] = phi, theta, psi
    xi[[PHID, THETAD, PSID]] = rates
    reference = np.array([*ref_xyz, 0.0, 0.0, ref_psi])
    path = tmp_path_factory.mktemp("log") / "f.csv"
    write_one(path, xi, reference)
    (row,) = read_flight_log(path)
    # 6 significant digits in the file: the round trip is that close.
    np.testing.assert_allclose(model_state(row), xi, rtol=2e-5, atol=1e-4)
    np.testing.assert_allclose(model_reference(row), reference, rtol=2e-6, atol=1e-4)
    np.testing.assert_allclose(motor_speeds(row), HOVER)  # type: ignore[arg-type]


def test_a_row_without_a_command_has_no_motor_speeds(tmp_path: Path) -> None:
    write_one(tmp_path / "f.csv", np.zeros(12), np.zeros(6), u_rad_s=None)
    rows = read_flight_log(tmp_path / "f.csv")
    assert motor_speeds(rows[0]) is None
    assert np.isnan(column(rows, "motor2_rad_s")).all()


def test_bad_files_are_refused_with_a_reason(tmp_path: Path) -> None:
    with pytest.raises(FlightLogError, match="cannot read"):
        read_flight_log(tmp_path / "missing.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("", encoding="utf-8")
    with pytest.raises(FlightLogError, match="empty file"):
        read_flight_log(empty)
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n", encoding="utf-8")
    with pytest.raises(FlightLogError, match="not a flight log: no column t_s"):
        read_flight_log(other)
    old = tmp_path / "old.csv"
    old.write_text(
        "t_s,stamp_ms,monotonic_s,verdict,status,x_m,xd_m_s,y_m,yd_m_s,z_m,zd_m_s,phi_rad,"
        "phid_rad_s,theta_rad,thetad_rad_s,psi_rad,psid_rad_s\n",
        encoding="utf-8",
    )
    with pytest.raises(FlightLogError, match="model-frame flight log of the earlier format"):
        read_flight_log(old)
    header_only = tmp_path / "header.csv"
    FlightLog(header_only).close()
    with pytest.raises(FlightLogError, match="no rows"):
        read_flight_log(header_only)
    assert read_flight_log(header_only, allow_empty=True) == []
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(FlightLogError, match="not a flight log"):
        read_flight_log(binary)
    write_one(tmp_path / "f.csv", np.zeros(12), np.zeros(6))
    (row,) = read_flight_log(tmp_path / "f.csv")
    row["north_m"] = "north"
    with pytest.raises(FlightLogError, match="column north_m: 'north' is not a number"):
        model_state(row)
