"""config/learning.yaml onto the dataclass configs: the dataclasses hold the defaults,
the YAML overrides them, and an unknown or mistyped key fails by name."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
from typing import Any, TypeVar

import yaml

T = TypeVar("T")

# A file every checkout of the repository has at its root.
_MARKER = pathlib.Path("launch") / "scenario.launch"


class ConfigError(ValueError):
    """A configuration file or section that cannot be used; the message names the key."""


def default_config_path() -> pathlib.Path | None:
    """config/learning.yaml of the repository ($SSMA_ROOT, else the checkout this package
    lives in: <root>/src/ssma_learning/src/ssma_learning/config.py); None when absent."""
    env = os.environ.get("SSMA_ROOT")
    root = pathlib.Path(env) if env else pathlib.Path(__file__).resolve().parents[4]
    path = root / "config" / "learning.yaml"
    return path if (root / _MARKER).is_file() and path.is_file() else None


def load_yaml(path: str | os.PathLike | None) -> dict[str, Any]:
    """The mapping in ``path``; {} for None. Raises ConfigError for a missing or non-mapping file."""
    if path is None:
        return {}
    path = pathlib.Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f"cannot read {path}: {err}") from err
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a mapping, not {type(data).__name__}")
    return data


def from_mapping(cls: type[T], mapping: dict[str, Any] | None, section: str) -> T:
    """``cls`` with its defaults overridden by ``mapping``; ``section`` names the keys in errors."""
    mapping = mapping or {}
    if not isinstance(mapping, dict):
        raise ConfigError(f"{section} must be a mapping, not {type(mapping).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    defaults = cls()
    values = {}
    for key, value in mapping.items():
        if key not in fields:
            raise ConfigError(f"unknown key {section}.{key} (known: {', '.join(sorted(fields))})")
        default = getattr(defaults, key)
        values[key] = _coerce(value, default, f"{section}.{key}")
    try:
        return dataclasses.replace(defaults, **values)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{section}: {err}") from err


def _coerce(value: Any, default: Any, key: str) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{key} must be true or false, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key} must be a number, got {value!r}")
        return float(value)
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} must be an integer, got {value!r}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key} must be a list, got {value!r}")
        return tuple(value)
    return value


def config_hash(*configs: Any) -> str:
    """A short, stable hash of dataclass configs (to tell datasets built differently apart)."""
    text = json.dumps([dataclasses.asdict(c) for c in configs], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
