"""The difficulty axes a sweep walks: what a value of each does to a configuration.

An axis is a dotted configuration key (``fault.motor.amplitude``, ``channel.loss``, ``fault.delay.delay``: any
number or ``[low, high]`` key of the QBot configuration) or one of the named axes of :data:`NAMED`. A value is
a number or a range written ``LOW-HIGH`` (``0.2-0.6``); a number given to a range key is the range of that one
number.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from qbot_lab.config import check_non_negative, merge, to_mapping
from qbot_lab.errors import ConfigError

__all__ = ["Axis", "NAMED", "get_axis", "parse_values", "value_label"]

Value = float | tuple[float, float]
_RANGE = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*-\s*(\d+(?:\.\d*)?|\.\d+)\s*$")


@dataclass(frozen=True)
class Axis:
    """A way to make runs harder: ``apply(config, value)`` is the configuration at ``value``."""

    name: str
    meaning: str
    apply: Callable[[Any, Value], Any]


def _set(config, key: str, value: Value):
    """``config`` with the dotted ``key`` set to ``value`` (a number widened to ``[v, v]`` for a range key)."""
    from qbot_lab.sim.config import experiment_config

    *path, last = key.split(".")
    values = to_mapping(config)
    table = values
    for part in path:
        if not isinstance(table.get(part), dict):
            raise ConfigError(f"unknown axis {key!r}: {part!r} is not a configuration table")
        table = table[part]
    if last not in table or isinstance(table[last], (dict, str, bool)):
        raise ConfigError(f"unknown axis {key!r}: not a number or range of the configuration")
    if isinstance(table[last], list) and not isinstance(value, tuple):
        value = (value, value)
    if isinstance(value, tuple) and not isinstance(table[last], list):
        raise ConfigError(f"axis {key!r} takes numbers, not the range {value_label(value)}")
    update: dict = {last: list(value) if isinstance(value, tuple) else value}
    for part in reversed(path):
        update = {part: update}
    return experiment_config(merge(values, update))


def _fault_amplitude(config, value):
    return _set(_set(config, "fault.motor.amplitude", value), "fault.fdi.amplitude", value)


def _tolerance_scale(config, value):
    base = to_mapping(config.tolerance)
    return config.replace(tolerance={key: float(value) * base[key] for key in base})


def _fault_scale(config, value):
    from qbot_lab.sim.config import fault_scaled

    return fault_scaled(config, value)


def _channel_scale(config, value):
    check_non_negative("channel.scale", value)
    channel = config.channel
    return config.replace(channel={"loss": min(1.0, float(value) * channel.loss),
                                   "burst_enter": min(1.0, float(value) * channel.burst_enter)})


def _lab_scale(config, value):
    from qbot_lab.sim.config import lab_tier

    return lab_tier(config, float(value))


#: Named axes: their meaning, and what a value does.
NAMED = {axis.name: axis for axis in (
    Axis("fault.amplitude", "motor-noise and FDI amplitude together (m/s)", _fault_amplitude),
    Axis("tolerance.scale", "every manufacturing tolerance of the configuration multiplied (1: as it is)",
         _tolerance_scale),
    Axis("lab.scale", "every lab departure multiplied (0: the design tier, 1: the lab tier)", _lab_scale),
    Axis("fault.scale", "motor-noise and FDI amplitudes multiplied (1: as configured)", _fault_scale),
    Axis("channel.scale", "the radio's isolated-loss and bad-spell-entry chances multiplied (1: as configured)",
         _channel_scale),
)}


def get_axis(name: str) -> Axis:
    """The named axis, or the dotted configuration key ``name``."""
    if name in NAMED:
        return NAMED[name]
    if "." not in name:
        raise ConfigError(f"unknown axis {name!r}; a dotted configuration key or one of {', '.join(NAMED)}")
    return Axis(name, f"the configuration key {name}", lambda config, value: _set(config, name, value))


def parse_values(text: str) -> list[Value]:
    """``--values`` as numbers and ranges: ``"0.01,0.02"``, ``"0.2-0.6,1-3"``."""
    values: list[Value] = []
    for token in (t for t in text.split(",") if t.strip()):
        match = _RANGE.match(token)
        try:
            values.append((float(match[1]), float(match[2])) if match else float(token))
        except ValueError:
            raise ConfigError(f"--values: {token.strip()!r} is not a number or a LOW-HIGH range") from None
    if not values:
        raise ConfigError("--values needs at least one value")
    if len(set(values)) != len(values):
        raise ConfigError(f"--values repeats a value: {text!r}")
    return values


def value_label(value: Value) -> str:
    """How a value is written: ``0.05`` or ``0.2-0.6``."""
    return f"{value[0]:g}-{value[1]:g}" if isinstance(value, tuple) else f"{value:g}"
