"""Config loading: the defaults are the paper's, and bad files are refused with file and key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from offboard.config import Config, ConfigError, default_config_path, load_config


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


def test_default_yaml_is_the_builtin_default() -> None:
    assert load_config(default_config_path()) == Config()


def test_defaults_are_the_papers_tuning() -> None:
    c = Config()
    assert (c.mpc.prediction_horizon, c.mpc.control_horizon, c.mpc.period_s) == (70, 5, 0.05)
    assert c.mpc.output_weights == (1, 1, 1, 0, 0, 10)
    assert c.mpc.input_weights == (0.01,) * 4
    assert [(k.output, k.min, k.max) for k in c.mpc.output_constraints] == [
        ("roll", -5.0, 5.0),
        ("pitch", -5.0, 5.0),
    ]
    assert c.vehicle.motor_max_rad_s[0] == pytest.approx(4500 * 2 * math.pi / 60)


def test_a_partial_file_keeps_the_other_defaults(tmp_path: Path) -> None:
    c = load_config(write(tmp_path, "mpc:\n  prediction_horizon: 30\n"))
    assert c.mpc.prediction_horizon == 30
    assert c.mpc.control_horizon == 5
    assert c.vehicle == Config().vehicle


@pytest.mark.parametrize(
    ("text", "key", "fragment"),
    [
        ("mpc:\n  prediction_horizont: 70\n", "mpc.prediction_horizont", "unknown key"),
        ("bogus: 1\n", "bogus", "unknown key"),
        ("mpc:\n  prediction_horizon: seventy\n", "mpc.prediction_horizon", "integer"),
        ("mpc:\n  prediction_horizon: 7.5\n", "mpc.prediction_horizon", "integer"),
        ("mpc:\n  period_s: true\n", "mpc.period_s", "number"),
        ("vehicle:\n  mass_kg: 0\n", "vehicle.mass_kg", "positive"),
        ("vehicle:\n  mass_kg: -4\n", "vehicle.mass_kg", "positive"),
        ("vehicle:\n  inertia_kg_m2: [0.033, 0, 0.066]\n", "vehicle.inertia_kg_m2", "positive"),
        ("vehicle:\n  inertia_kg_m2: [0.033, 0.066]\n", "vehicle.inertia_kg_m2", "3 values"),
        ("mpc:\n  prediction_horizon: 4\n", "mpc.control_horizon", "M = 5 > N = 4"),
        (
            "vehicle:\n  motor_min_rpm: [0, 0, 5000, 0]\n",
            "vehicle.motor_max_rpm",
            "motor 3",
        ),
        (
            "mpc:\n  output_constraints:\n    - {output: roll, min: 5, max: -5}\n",
            "mpc.output_constraints[0].min",
            "min 5.0 >= max -5.0",
        ),
        (
            "mpc:\n  output_constraints:\n    - {output: rol, min: -5, max: 5}\n",
            "mpc.output_constraints[0].output",
            "not one of",
        ),
        ("mpc:\n  prediction_model: fitted\n", "mpc.prediction_model", "not one of"),
        ("vehicle: 3\n", "vehicle", "mapping"),
    ],
)
def test_bad_values_name_the_file_and_the_key(
    tmp_path: Path, text: str, key: str, fragment: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.key == key
    assert info.value.path == str(path)
    assert str(path) in str(info.value)
    assert key in str(info.value)
    assert fragment in str(info.value)


def test_unreadable_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_config(write(tmp_path, "mpc: [unclosed\n"))
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_config(write(tmp_path, "- 1\n- 2\n"))


def test_config_is_frozen() -> None:
    c = Config()
    with pytest.raises(AttributeError):
        c.mpc.prediction_horizon = 3  # type: ignore[misc]
