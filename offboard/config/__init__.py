"""Configuration: YAML loaded into frozen, validated dataclasses.

* :mod:`offboard.config.declare`: the declared-config machinery (range metadata, one
  validator, the mapping -> dataclass parser); pure.
* :mod:`offboard.config.schema`: the flight configuration's sections; pure, what
  ``offboard.core`` imports.
* :mod:`offboard.config.loader`: reads the YAML file; finds the shipped ``default.yaml``.

Errors name the file and the dotted key; unknown keys are refused; loading is
all-or-nothing: a bad file never half-applies.
"""

from __future__ import annotations

from offboard.config.declare import Bounds, bounds, positive
from offboard.config.loader import default_config_path, load_config, load_file, read_mapping
from offboard.config.schema import (
    OUTPUT_NAMES,
    RPM_TO_RAD_S,
    AutopilotConfig,
    BacksteppingConfig,
    Config,
    DaemonConfig,
    LinkConfig,
    MissionConfig,
    MPCConfig,
    OutputConstraint,
    PIDConfig,
    ReferenceConfig,
    SafetyConfig,
    SessionConfig,
    SolverConfig,
    StepConfig,
    VehicleConfig,
    config_from_mapping,
    profile_config,
)
from offboard.errors import ConfigError

__all__ = [
    "OUTPUT_NAMES",
    "RPM_TO_RAD_S",
    "AutopilotConfig",
    "BacksteppingConfig",
    "Bounds",
    "Config",
    "ConfigError",
    "DaemonConfig",
    "LinkConfig",
    "MPCConfig",
    "MissionConfig",
    "OutputConstraint",
    "PIDConfig",
    "ReferenceConfig",
    "SafetyConfig",
    "SessionConfig",
    "SolverConfig",
    "StepConfig",
    "VehicleConfig",
    "bounds",
    "config_from_mapping",
    "default_config_path",
    "load_config",
    "load_file",
    "positive",
    "profile_config",
    "read_mapping",
]
