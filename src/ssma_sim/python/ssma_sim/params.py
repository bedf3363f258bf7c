"""Parameters from rosparam-like mappings into config dataclasses, checked key by key. ROS-free."""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or out of range."""

    def __init__(self, key: str, reason: str):
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason


def require(key: str, ok: bool, reason: str) -> None:
    """Raise ConfigError(key, reason) unless ``ok``."""
    if not ok:
        raise ConfigError(key, reason)


T = typing.TypeVar("T")


def load_config(cls: type[T], values: Mapping[str, object]) -> T:
    """Build the dataclass ``cls`` from ``values`` (e.g. rosparam), checking each value.

    Keys missing from ``values`` keep the dataclass default. Raises :class:`ConfigError`
    naming the key for an unknown key, a value of the wrong type (a bool or a string
    where a number is expected, a non-integral int) or a value out of range.
    """
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in values.items():
        if key not in names:
            raise ConfigError(key, "unknown parameter")
        kwargs[key] = _coerce(key, value, hints[key])
    return cls(**kwargs)


def _coerce(key: str, value: object, kind: type) -> object:
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"expected true or false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"expected an integer, got {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, f"expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(key, f"expected a finite number, got {value!r}")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"expected a string, got {value!r}")
        return value
    raise ConfigError(key, f"unsupported parameter type {kind!r}")
