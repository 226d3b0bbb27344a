"""Reading configuration files: YAML text from disk into the declared dataclasses.

The only part of :mod:`offboard.config` that touches files. The parsing and validation are
pure (:func:`offboard.config.declare.parse`); this module adds reading the file, the YAML
syntax, and finding the shipped default (package data, so it is found from an installed
wheel as well as from the source tree).
"""

from __future__ import annotations

import importlib.resources
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from offboard.config.declare import parse
from offboard.config.schema import Config, config_from_mapping
from offboard.errors import ConfigError

T = TypeVar("T")

DEFAULT_CONFIG_NAME = "default.yaml"
"""The shipped default config, package data of :mod:`offboard.config`."""


_SafeLoader: type[yaml.SafeLoader] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's safe loader when PyYAML was built with it (8x faster), else the Python one."""


class _Loader(_SafeLoader):  # type: ignore[valid-type,misc]
    """PyYAML's safe loader, also reading ``1e3`` (an exponent without a sign) as a number.

    YAML 1.1, which PyYAML implements, reads ``1e308`` as the *string* '1e308'; YAML 1.2 and
    every reader of the file take it as a number. Reading it as one lets the range check
    refuse it with the allowed range instead of a puzzling "expected a number".
    """


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def read_mapping(path: str | Path) -> Mapping[str, Any]:
    """The top-level mapping of a YAML file (an empty file is an empty mapping).

    Raises:
        ConfigError: the file cannot be read, is not YAML, or is not a mapping (naming it).
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"cannot read: {err.strerror}", path=source) from err
    except UnicodeDecodeError as err:
        raise ConfigError(f"not UTF-8 text: {err.reason}", path=source) from err
    try:
        data = yaml.load(text, Loader=_Loader)  # a SafeLoader: plain data only
    except yaml.YAMLError as err:
        raise ConfigError(f"invalid YAML: {err}", path=source) from err
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError("top level must be a mapping", path=source)
    return data


def load_file(cls: type[T], path: str | Path) -> T:
    """Load and validate the YAML file ``path`` into the declared dataclass ``cls``.

    Raises:
        ConfigError: naming the file and the dotted key of the first bad value.
    """
    return parse(cls, read_mapping(path), str(path))


def load_config(path: str | Path | None = None) -> Config:
    """Load and validate a YAML config file; ``None`` gives the built-in defaults (the flight
    profile). A top-level ``profile: paper`` starts the file from the paper's MPC values.

    Raises:
        ConfigError: the file cannot be read or parsed, or a value is invalid. The message
            names the file and the dotted key.
    """
    if path is None:
        return Config()
    return config_from_mapping(read_mapping(path), str(path))


def default_config_path() -> Path:
    """Path of the shipped default config (package data, equal to ``Config()``).

    Raises:
        ConfigError: the package is installed in a form without files on disk (a zip).
    """
    return package_file("offboard.config", DEFAULT_CONFIG_NAME)


def package_file(package: str, name: str) -> Path:
    """Path of the package data file ``name`` of ``package``, found where it is installed.

    Raises:
        ConfigError: the package is installed in a form without files on disk (a zip).
    """
    resource = importlib.resources.files(package).joinpath(name)
    if not isinstance(resource, Path):
        raise ConfigError(f"the package data {name} is not a file on disk")
    return resource


__all__ = ["default_config_path", "load_config", "load_file", "package_file", "read_mapping"]
