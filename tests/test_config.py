"""Config loading: the defaults are the paper's, and bad files are refused with file and key."""

from __future__ import annotations

import ast
import copy
import dataclasses
import math
import random
import typing
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

import pytest
import yaml

import offboard.config.declare
import offboard.config.schema
from offboard.config import Config, ConfigError, default_config_path, load_config, profile_config
from offboard.config.declare import BOUNDS_KEY, Bounds, field_bounds
from offboard_tools.sitl import config_to_mapping
from sim.config import (
    EmulatorConfig,
    default_emulator_config_path,
    emulator_config_from_mapping,
    load_emulator_config,
)

ROOT = Path(__file__).resolve().parents[1]


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


def test_default_yaml_is_the_builtin_default() -> None:
    assert load_config(default_config_path()) == Config()


def test_the_default_is_package_data_next_to_the_schema() -> None:
    assert default_config_path() == ROOT / "offboard" / "config" / "default.yaml"
    assert not (ROOT / "config" / "default.yaml").exists()  # one file, not two copies


def test_emulator_yaml_is_the_builtin_emulator_default() -> None:
    assert load_emulator_config(default_emulator_config_path()) == EmulatorConfig()
    assert load_emulator_config(None) == EmulatorConfig()


def _keys(tp: Any, value: Any, prefix: str = "") -> set[str]:
    """Every dotted key of ``value`` (YAML data) that the schema ``tp`` has, down to leaves."""
    if dataclasses.is_dataclass(tp) and isinstance(value, dict):
        hints = get_type_hints(tp)
        out = set()
        for name, item in value.items():
            key = f"{prefix}.{name}" if prefix else name
            out.add(key)
            if name in hints:
                out |= _keys(hints[name], item, key)
        return out
    return set()


def _schema_keys(tp: type[Any], prefix: str = "") -> set[str]:
    out = set()
    for name, hint in get_type_hints(tp).items():
        key = f"{prefix}.{name}" if prefix else name
        out.add(key)
        if dataclasses.is_dataclass(hint):
            out |= _schema_keys(hint, key)  # type: ignore[arg-type]
    return out


@pytest.mark.parametrize(
    ("cls", "path"),
    [(Config, default_config_path()), (EmulatorConfig, default_emulator_config_path())],
)
def test_the_shipped_defaults_spell_out_every_key_and_nothing_else(
    cls: type[Any], path: Path
) -> None:
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    if cls is Config:
        assert data.pop("profile") == "flight"
    assert _keys(cls, data) == _schema_keys(cls)


def test_the_paper_profile_is_the_papers_tuning() -> None:
    c = profile_config("paper")
    assert (c.mpc.prediction_horizon, c.mpc.control_horizon, c.mpc.period_s) == (70, 5, 0.05)
    assert c.mpc.output_weights == (1, 1, 1, 0, 0, 10)
    assert c.mpc.input_weights == (0.01,) * 4
    assert (c.mpc.actuator_delay_s, c.mpc.motor_time_constant_s) == (0.0, 0.0)
    assert [(k.output, k.min, k.max) for k in c.mpc.output_constraints] == [
        ("roll", -5.0, 5.0),
        ("pitch", -5.0, 5.0),
    ]
    assert c.vehicle.motor_max_rad_s[0] == pytest.approx(4500 * 2 * math.pi / 60)


def test_the_flight_profile_is_the_default_and_differs_from_the_paper_only_in_the_mpc() -> None:
    flight, paper = Config(), profile_config("paper")
    assert profile_config("flight") == flight
    assert flight.replace(mpc=paper.mpc) == paper
    assert flight.mpc.input_weights != paper.mpc.input_weights
    assert flight.mpc.actuator_delay_s > 0.0
    assert flight.mpc.motor_time_constant_s > 0.0


def test_a_file_starts_from_its_profile_and_overrides_it(tmp_path: Path) -> None:
    c = load_config(write(tmp_path, "profile: paper\nmpc:\n  prediction_horizon: 30\n"))
    paper = profile_config("paper").mpc
    assert c.mpc.prediction_horizon == 30
    assert c.mpc.input_weights == paper.input_weights
    assert c.mpc.actuator_delay_s == 0.0
    with pytest.raises(ConfigError, match="key 'profile': unknown profile 'fast'"):
        load_config(write(tmp_path, "profile: fast\n"))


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
        ("emulator:\n  seed: 1\n", "emulator", "unknown key"),  # the sim's, not the flight's
        ("mpc:\n  prediction_horizon: seventy\n", "mpc.prediction_horizon", "integer"),
        ("mpc:\n  prediction_horizon: 7.5\n", "mpc.prediction_horizon", "integer"),
        ("mpc:\n  prediction_horizon: 0\n", "mpc.prediction_horizon", "[1, 1000] steps"),
        ("mpc:\n  period_s: true\n", "mpc.period_s", "number"),
        ("mpc:\n  period_s: .nan\n", "mpc.period_s", "finite"),
        ("mpc:\n  period_s: .inf\n", "mpc.period_s", "finite"),
        ("mpc:\n  period_s: 1.0e308\n", "mpc.period_s", "[0.001, 1] s"),
        ("vehicle:\n  mass_kg: 0\n", "vehicle.mass_kg", "must be in [0.01, 1000] kg"),
        ("vehicle:\n  mass_kg: -4\n", "vehicle.mass_kg", "got -4"),
        (
            "vehicle:\n  inertia_kg_m2: [0.033, 0, 0.066]\n",
            "vehicle.inertia_kg_m2",
            "element [1]: must be in [1e-06, 1000] kg m^2",
        ),
        ("vehicle:\n  inertia_kg_m2: [0.033, 0.066]\n", "vehicle.inertia_kg_m2", "3 values"),
        ("vehicle:\n  thrust_coefficient_n_s2: 0\n", "vehicle.thrust_coefficient_n_s2", "positive"),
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
        ("reference:\n  helix_duration_s: forever\n", "reference.helix_duration_s", "number"),
        ("reference:\n  helix_duration_s: -1\n", "reference.helix_duration_s", "positive"),
        ("mission:\n  home_latitude_deg: 95\n", "mission.home_latitude_deg", "[-89, 89] deg"),
        ("mission:\n  home_latitude_deg: 45\n", "mission.home_latitude_deg", "or neither"),
        ("link:\n  heartbeat_timeout_s: 1.0e308\n", "link.heartbeat_timeout_s", "600] s"),
        ("daemon:\n  motor_channels: [0, 1, 1, 2]\n", "daemon.motor_channels", "distinct"),
        ("daemon:\n  motor_channels: [0, 1, 2, 8]\n", "daemon.motor_channels", "[0, 7]"),
        ("daemon:\n  arm_on_start: 1\n", "daemon.arm_on_start", "true or false"),
        ("safety:\n  max_tilt_deg: 90\n", "safety.max_tilt_deg", "(0, 90) deg"),
        ("solver:\n  deadline_s: 9.2e18\n", "solver.deadline_s", "(0, 1] s"),
        ("pid:\n  altitude_gains: [0, 0.3, 3.0]\n", "pid.altitude_gains", "kp > 0"),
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


@pytest.mark.parametrize(
    ("text", "key", "fragment"),
    [
        ("command_timeout_s: 1.0e308\n", "command_timeout_s", "must be in [0.01, 10] s"),
        ("input_delay_s: 9.2e18\n", "input_delay_s", "must be in [0, 1] s"),
        ("noise_angle_deg: 1.0e308\n", "noise_angle_deg", "must be in [0, 30] deg"),
        ("telemetry_rate_hz: 0\n", "telemetry_rate_hz", "[0.1, 1000] Hz"),
        ("mass_scale: 100\n", "mass_scale", "[0.1, 10]"),
        ("seed: -1\n", "seed", "[0, 4294967295]"),
        ("motor_max_rpm: [4500, 4500, -1, 4500]\n", "motor_max_rpm", "element [2]"),
        ("motor_max_rpm: fast\n", "motor_max_rpm", "expected a list"),
        ("gusts: [[1.0]]\n", "gusts[0]", "duration_s"),
        ("gusts: [[1.0, 0.2, 1.0e9]]\n", "gusts", "element [0][2]"),
        ("initial_attitude_deg: [95, 0, 0]\n", "initial_attitude_deg", "+-90"),
        ("listen_url: tcp:1.2.3.4:5\n", "listen_url", "udpin:HOST:PORT"),
        ("clock: sometimes\n", "clock", "not one of"),
        ("mpc:\n  period_s: 0.05\n", "mpc", "unknown key"),  # a flight key in the sim's file
    ],
)
def test_bad_emulator_values_name_the_file_the_key_and_the_range(
    tmp_path: Path, text: str, key: str, fragment: str
) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_emulator_config(path)
    assert (info.value.key, info.value.path) == (key, str(path))
    assert f"{path}, key '{key}'" in str(info.value)
    assert fragment in str(info.value)


def test_code_built_sections_are_checked_like_files() -> None:
    with pytest.raises(ConfigError, match=r"input_delay_s.*must be in"):
        EmulatorConfig(input_delay_s=9.2e18)
    with pytest.raises(ConfigError, match=r"mass_kg.*got nan"):
        dataclasses.replace(Config().vehicle, mass_kg=math.nan)


def test_a_union_is_checked_against_every_member() -> None:
    @dataclasses.dataclass(frozen=True)
    class Either:
        value: int | tuple[int, int] | None = None

    assert offboard.config.declare.parse(Either, {"value": [1, 2]}).value == (1, 2)
    assert offboard.config.declare.parse(Either, {"value": 3}).value == 3
    with pytest.raises(ConfigError, match=r"expected one of int, list, null") as info:
        offboard.config.declare.parse(Either, {"value": "three"}, "f.yaml")
    assert (info.value.key, info.value.path) == ("value", "f.yaml")


def _numeric(tp: Any) -> bool:
    """Whether the annotation holds numbers (int or float, possibly in tuples / unions)."""
    if tp in (int, float):
        return True
    return any(_numeric(a) for a in get_args(tp) if a is not Ellipsis)


def _sections(tp: type[Any]) -> set[type[Any]]:
    out = {tp}
    for hint in get_type_hints(tp).values():
        for inner in (hint, *get_args(hint)):
            if dataclasses.is_dataclass(inner) and isinstance(inner, type):
                out |= _sections(inner)
    return out


@pytest.mark.parametrize("root", [Config, EmulatorConfig])
def test_every_number_declares_a_physical_range(root: type[Any]) -> None:
    for section in _sections(root):
        hints = get_type_hints(section)
        for f in dataclasses.fields(section):
            if _numeric(hints[f.name]) and not (
                get_origin(hints[f.name]) is typing.Literal or hints[f.name] is bool
            ):
                declared = field_bounds(section, f.name)
                assert isinstance(declared, Bounds), f"{section.__name__}.{f.name}"
                assert math.isfinite(declared.lo)
                assert math.isfinite(declared.hi)
                assert declared.lo < declared.hi
                assert BOUNDS_KEY in f.metadata


@pytest.mark.parametrize("module", [offboard.config.declare, offboard.config.schema])
def test_the_schema_modules_are_pure(module: Any) -> None:
    tree = ast.parse(Path(module.__file__).read_text(encoding="utf-8"))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module)
    forbidden = {"os", "pathlib", "io", "yaml", "socket", "time", "importlib", "sim"}
    assert not {m.split(".")[0] for m in imported} & forbidden
    assert "offboard.config.loader" not in imported


# --- fuzz: random mutations of the default config end in values or clean ConfigErrors -----

JUNK: list[Any] = [
    None,
    True,
    False,
    0,
    -1,
    1,
    2**70,
    -(2**70),
    0.5,
    -1e-9,
    1e308,
    -1e308,
    float("nan"),
    float("inf"),
    "",
    "x",
    "1.0",
    [],
    [1],
    [1, 2, 3, 4, 5, 6, 7, 8, 9],
    [[1, 2]],
    {},
    {"a": 1},
    {1: 2},
]


def _paths(value: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [path]
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, (*path, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += _paths(v, (*path, i))
    return out


def _mutate(data: dict[str, Any], rng: random.Random) -> dict[str, Any]:
    data = copy.deepcopy(data)
    for _ in range(rng.randint(1, 3)):
        path = rng.choice(_paths(data)[1:])
        parent: Any = data
        for step in path[:-1]:
            parent = parent[step]
        leaf = path[-1]
        action = rng.random()
        if action < 0.6:
            parent[leaf] = copy.deepcopy(rng.choice(JUNK))
        elif action < 0.75:
            old = parent[leaf]
            if isinstance(old, int | float) and not isinstance(old, bool):
                parent[leaf] = old * rng.choice([-1, 0, 10, 1e6, 1e300])
        elif action < 0.85:
            del parent[leaf]
        elif isinstance(parent, dict):
            parent[f"{leaf}_typo"] = 1
        else:
            parent.append(copy.deepcopy(parent[leaf]))
    return data


@pytest.mark.parametrize(
    ("name", "default", "build"),
    [
        ("flight", Config(), offboard.config.schema.config_from_mapping),
        ("emulator", EmulatorConfig(), emulator_config_from_mapping),
    ],
)
def test_fuzzed_configs_fail_only_with_config_errors(
    tmp_path: Path, name: str, default: Any, build: Any
) -> None:
    rng = random.Random(20240611)
    base = config_to_mapping(default)
    outcomes = {"ok": 0, "refused": 0}
    for i in range(200):
        mutated = _mutate(base, rng)
        text = yaml.safe_dump(mutated)
        path = tmp_path / f"{name}{i}.yaml"
        path.write_text(text, encoding="utf-8")
        error: ConfigError | None = None
        try:
            loaded = (load_config if name == "flight" else load_emulator_config)(path)
        except ConfigError as err:
            error = err
        if error is not None:
            assert error.path == str(path)
            assert str(error).startswith(str(path))
            outcomes["refused"] += 1
        else:
            assert loaded == build(yaml.safe_load(text))
            outcomes["ok"] += 1
    assert outcomes["refused"] > 100, outcomes


def test_unreadable_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_config(write(tmp_path, "mpc: [unclosed\n"))
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_config(write(tmp_path, "- 1\n- 2\n"))
    binary = tmp_path / "b.yaml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_config(binary)


def test_config_is_frozen() -> None:
    c = Config()
    with pytest.raises(AttributeError):
        c.mpc.prediction_horizon = 3  # type: ignore[misc]


def test_the_sitl_config_only_moves_the_daemons_files_to_the_current_directory() -> None:
    sitl = load_config(ROOT / "config" / "sitl.yaml")
    assert (sitl.daemon.log_dir, sitl.mission.storage_path) == ("./logs", "./mission.json")
    default = Config()
    assert sitl.link == default.link  # the emulator's and ground stations' default ports
    moved = default.replace(
        daemon=dataclasses.replace(default.daemon, log_dir="./logs"),
        mission=dataclasses.replace(default.mission, storage_path="./mission.json"),
    )
    assert sitl == moved
