"""The configuration schema's helpers: value checks, and nested dataclasses read from and written to TOML/JSON.

Every configuration of the package (the testbed's :class:`~qbot_lab.sim.config.ExperimentConfig`, the CAV
platoon's, the training settings) is a tree of frozen dataclasses built with :func:`from_mapping`, which refuses
unknown keys and wrong types, and written back with :func:`to_mapping`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import typing
from collections.abc import Mapping
from typing import Any

from .errors import ConfigError

__all__ = ["check_bool", "check_finite", "check_positive", "check_non_negative", "check_range", "check_loss",
           "check_replay", "check_choices", "onset_pair", "is_multiple", "merge", "from_mapping", "to_mapping",
           "read_toml"]


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_finite(name: str, value: float) -> None:
    """Refuse a value of key ``name`` that is not a finite number (:class:`ConfigError`)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be finite, got {value!r}")


def check_bool(name: str, value: object) -> None:
    """Refuse a value of key ``name`` that is not ``true`` or ``false``."""
    if not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false, got {value!r}")


def check_positive(name: str, value: float) -> None:
    """Refuse a value of key ``name`` that is not a finite number above 0."""
    check_finite(name, value)
    if value <= 0:
        raise ConfigError(f"{name} must be positive, got {value!r}")


def check_non_negative(name: str, value: float) -> None:
    """Refuse a value of key ``name`` that is not a finite number at or above 0."""
    check_finite(name, value)
    if value < 0:
        raise ConfigError(f"{name} must not be negative, got {value!r}")


def is_multiple(value: float, step: float) -> bool:
    """Whether ``value`` is a whole number of ``step`` (to rounding)."""
    ratio = value / step
    return abs(ratio - round(ratio)) < 1e-9 * max(1.0, ratio)


def check_range(name: str, value: tuple[float, float], low: float = 0.0, strict: bool = False) -> None:
    """Refuse a ``[low, high]`` pair that is not finite, reversed, or below ``low`` (at or below, ``strict``)."""
    if len(value) != 2:
        raise ConfigError(f"{name} must be a [low, high] pair, got {list(value)!r}")
    for item in value:
        check_finite(name, item)
    if value[0] > value[1]:
        raise ConfigError(f"{name} is reversed: {list(value)!r} (low must not exceed high)")
    if value[0] < low or (strict and value[0] <= low):
        raise ConfigError(f"{name} must lie above {low}, got {list(value)!r}")


def check_loss(key: str, loss: tuple[float, float], whole: str) -> None:
    """Refuse a ``[fault.*]`` ``loss`` range ``key`` that is not a range within [0, 1): at 1 the ``whole`` is
    lost."""
    check_range(key, loss)
    if loss[1] >= 1.0:
        raise ConfigError(f"{key} must stay below 1 ({whole}), got {list(loss)}")


def check_replay(length: tuple[float, float], start: tuple[float, float]) -> None:
    """Refuse ``[fault.replay]`` ranges that are not ranges, or a playback ``start`` (s) that leaves no room for
    the longest recorded stretch (``length``, s) before it."""
    check_range("fault.replay.length", length, strict=True)
    check_range("fault.replay.start", start)
    if start[0] < length[1]:
        raise ConfigError(f"fault.replay.start ({start[0]} s) must leave room for the longest stretch "
                          f"(fault.replay.length up to {length[1]} s) before it")


def check_choices(name: str, value: tuple[int, ...]) -> None:
    """Refuse an empty list, or one with anything but positive whole numbers (robots, links)."""
    if not value or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in value):
        raise ConfigError(f"{name} must be a non-empty list of positive whole numbers, got {list(value)!r}")


def merge(base: dict, update: Mapping) -> dict:
    """``base`` with ``update`` merged in, table by table (neither is changed)."""
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def onset_pair(onset: Any) -> tuple[float, float]:
    """``fault.onset`` (one number of seconds, or a ``[low, high]`` range) as a checked (low, high) pair:
    finite, at least 0, not reversed."""
    pair = (onset, onset) if not isinstance(onset, (list, tuple)) else tuple(onset)
    if len(pair) != 2 or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in pair):
        raise ConfigError(f"fault.onset must be a number of seconds or a [low, high] pair, got {onset!r}")
    check_range("fault.onset", tuple(float(v) for v in pair))
    return float(pair[0]), float(pair[1])


def to_mapping(config: Any) -> dict:
    """The configuration as plain nested dicts of JSON- and TOML-ready values (tuples become lists).

    A section that is not a dataclass writes itself with its own ``to_mapping()`` method (the fault sections,
    whose tables come from the registered fault classes). A field whose metadata says ``omit_default`` is left out
    while it holds its default (a setting added later, so that the configurations written before read the same).
    """
    return json.loads(json.dumps(_plain(config)))


def _plain(value: Any) -> Any:
    if hasattr(value, "to_mapping") and not dataclasses.is_dataclass(value):
        return value.to_mapping()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if not (f.metadata.get("omit_default") and _is_default(f, getattr(value, f.name)))}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _is_default(f: dataclasses.Field, value: Any) -> bool:
    """Whether ``value`` is field ``f``'s default (its default factory's value, for a table)."""
    if f.default_factory is not dataclasses.MISSING:
        return value == f.default_factory()
    return value == f.default


def from_mapping(values: Mapping[str, Any], cls: type, prefix: str = "") -> Any:
    """Build a configuration of dataclass ``cls`` from nested mappings, refusing unknown keys and wrong types.

    Missing keys take their defaults. Integers are accepted where floats are expected. A section class that is
    not a dataclass reads itself with its own ``from_mapping(values, prefix)`` class method.
    """
    if not dataclasses.is_dataclass(cls) and hasattr(cls, "from_mapping"):
        return cls.from_mapping(values, prefix)
    if not isinstance(values, Mapping):
        raise ConfigError(f"{prefix.rstrip('.') or 'configuration'} must be a table, got {values!r}")
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"unknown configuration key {prefix}{unknown[0]!r}; known: {', '.join(sorted(known))}")
    kwargs = {}
    for name, value in values.items():
        kind = hints[name]
        if dataclasses.is_dataclass(kind) or hasattr(kind, "from_mapping"):
            kwargs[name] = from_mapping(value, kind, f"{prefix}{name}.")
        elif typing.get_origin(kind) is tuple:
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f"{prefix}{name} must be a list, got {value!r}")
            item = typing.get_args(kind)[0]
            kwargs[name] = tuple(float(v) if item is float and _is_number(v) else v for v in value)
        elif kind is float and isinstance(value, int) and not isinstance(value, bool):
            kwargs[name] = float(value)
        elif kind is str and not isinstance(value, str):
            raise ConfigError(f"{prefix}{name} must be a string, got {value!r}")
        else:
            kwargs[name] = value
    return cls(**kwargs)


def read_toml(path) -> dict:
    """The tables of a TOML file; a missing or malformed file is a :class:`ConfigError` naming it."""
    import tomllib
    from pathlib import Path

    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"configuration file not found: {path}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"configuration file {path} is not valid TOML: {exc}") from None
