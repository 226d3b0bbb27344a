"""``offboard plot``: a flight log drawn as a PNG; clear errors for what cannot be drawn."""

from __future__ import annotations

import dataclasses
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from offboard.cli import main
from offboard.config import Config
from offboard.config.schema import StepConfig
from offboard.core.model import THETA, Z
from offboard.io.flightlog import FlightLog, read_flight_log
from offboard.operator.plot import (
    Limits,
    draw_flight,
    limits_from_config,
    pyplot,
    rung_labels,
)
from offboard_tools.sitl import fly_sitl

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    """Width and height of a PNG (its IHDR chunk), after checking the signature."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def synthetic_log(path: Path) -> Path:
    """A log written by FlightLog itself: a takeoff, a hold with a relaxed tick, a handover."""
    log = FlightLog(path)
    ref = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    for k in range(60):
        xi = np.zeros(12)
        xi[Z] = min(10.0, 0.5 * k * 0.05 * 10)
        xi[THETA] = 0.05 * np.sin(k / 5)
        session = "takeoff" if k < 20 else ("hold" if k < 50 else "handover")
        if k < 50:
            rung, verdict, u = ("relaxed" if k == 30 else "optimal"), "command", np.full(4, 193.0)
        else:
            rung, verdict, u = "none", "handover", None
        log.write(
            t_s=k * 0.05,
            stamp_ms=k * 50,
            monotonic_s=100.0 + k * 0.05,
            verdict=verdict,
            status=rung,
            state=xi,
            reference=ref,
            u_rad_s=u,
            solve_time_s=2e-5,
            slack=0.0,
            iterations=3,
            state_age_s=0.0,
            session=session,
            command_latency_s=None if u is None else 3e-4,
        )
    log.close()
    return path


@pytest.mark.slow
def test_offboard_plot_draws_a_real_flight(tmp_path: Path) -> None:
    steps = (StepConfig(at_s=0.5, output="x", value=2.0), StepConfig(2.0, "y", -1.0))
    config = Config()
    config = config.replace(
        reference=dataclasses.replace(config.reference, kind="steps", steps=steps)
    )
    result = fly_sitl(config, 4.0, lockstep=True, workdir=tmp_path / "sitl", after_s=0.0)
    out = tmp_path / "out" / "flight.png"
    out.parent.mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "offboard.cli", "plot", str(result.flight_log), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(out)
    assert png_size(out) == (1100, 1500)
    assert out.stat().st_size > 50_000  # seven panels of lines, not a blank canvas
    # By default the PNG goes beside the log.
    assert main(["plot", str(result.flight_log)]) == 0
    assert png_size(Path(result.flight_log).with_suffix(".png")) == (1100, 1500)


def test_a_synthetic_log_is_drawn_with_the_configs_limits(tmp_path: Path) -> None:
    log = synthetic_log(tmp_path / "flight.csv")
    config_path = tmp_path / "vehicle.yaml"
    config_path.write_text("safety: {max_tilt_deg: 5.0}\n", encoding="utf-8")
    out = tmp_path / "flight.png"
    assert main(["plot", str(log), "--out", str(out), "--config", str(config_path)]) == 0
    assert png_size(out) == (1100, 1500)


def labels(ax: Any) -> list[str]:
    return [line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")]


def test_the_tilt_panel_has_limit_lines_only_when_a_config_gives_them(tmp_path: Path) -> None:
    rows = read_flight_log(synthetic_log(tmp_path / "flight.csv"))
    plt = pyplot()
    without = draw_flight(plt, rows, None, "no config")
    assert labels(without.axes[3]) == ["roll", "pitch"]
    limits = limits_from_config(Config())
    # The default MPC band is +-5 deg on roll and on pitch; the envelope (45 deg) is far away.
    assert limits.roll_band_deg == (-5.0, 5.0)
    assert limits.pitch_band_deg == (-5.0, 5.0)
    with_config = draw_flight(plt, rows, limits, "default config")
    assert labels(with_config.axes[3]) == ["roll", "pitch", "MPC roll band", "MPC pitch band"]
    near = Limits((-5.0, 5.0), None, max_tilt_deg=4.0, motor_max_rad_s=(200.0,) * 4)
    assert "envelope" in labels(draw_flight(plt, rows, near, "near the envelope").axes[3])
    for fig in (without, with_config):
        plt.close(fig)


def test_a_pitch_band_is_flipped_into_mavlink_signs() -> None:
    config = Config()
    bands = tuple(
        dataclasses.replace(c, min=-2.0, max=6.0) if c.output == "pitch" else c
        for c in config.mpc.output_constraints
    )
    config = config.replace(mpc=dataclasses.replace(config.mpc, output_constraints=bands))
    # model theta in [-2, 6] deg (theta > 0: nose down) is MAVLink pitch in [-6, 2].
    assert limits_from_config(config).pitch_band_deg == (-6.0, 2.0)


def test_rungs_fall_back_to_the_verdict_when_no_command_was_computed(tmp_path: Path) -> None:
    rows = read_flight_log(synthetic_log(tmp_path / "flight.csv"))
    found = rung_labels(rows)
    assert found[0] == "optimal"
    assert found[30] == "relaxed"
    assert found[-1] == "handover"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "cannot read"),
        ("", "empty file, not a flight log"),
        ("a,b\n1,2\n", "not a flight log: no column t_s"),
        ("t_s,x_m,y_m,z_m,phi_rad,theta_rad,psi_rad\n", "model-frame flight log"),
    ],
)
def test_bad_input_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str | None, message: str
) -> None:
    path = tmp_path / "log.csv"
    if content is not None:
        path.write_text(content, encoding="utf-8")
    assert main(["plot", str(path)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("offboard: error: ")
    assert message in err
    assert "Traceback" not in err
    assert not path.with_suffix(".png").exists()


def test_a_header_only_log_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "log.csv"
    FlightLog(path).close()
    assert main(["plot", str(path)]) == 1
    assert "no rows" in capsys.readouterr().err


def test_an_unwritable_output_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = synthetic_log(tmp_path / "flight.csv")
    assert main(["plot", str(log), "--out", str(tmp_path / "missing" / "f.png")]) == 1
    assert "cannot write" in capsys.readouterr().err


def test_without_matplotlib_the_install_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    log = synthetic_log(tmp_path / "flight.csv")
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now fails
    assert main(["plot", str(log)]) == 1
    err = capsys.readouterr().err
    assert "matplotlib is not installed: pip install 'offboard[plots]'" in err
    assert "Traceback" not in err
