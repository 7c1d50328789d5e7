"""Validated, frozen configuration of one experiment: the one place for every default number.

Physical constants of the robot (masses, motor constants, geometry) live in the MJCF file
``assets/mjcf/qbot2e/qbot2e.xml``; everything else that a user may change lives here.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .errors import ConfigError

__all__ = [
    "SimConfig",
    "ReferenceConfig",
    "ControllerConfig",
    "PlatoonConfig",
    "FaultConfig",
    "ExperimentConfig",
    "from_mapping",
    "to_mapping",
    "load_config",
]


def _check_finite(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be finite, got {value!r}")


def _check_positive(name: str, value: float) -> None:
    _check_finite(name, value)
    if value <= 0:
        raise ConfigError(f"{name} must be positive, got {value!r}")


def _check_non_negative(name: str, value: float) -> None:
    _check_finite(name, value)
    if value < 0:
        raise ConfigError(f"{name} must not be negative, got {value!r}")


def _is_multiple(value: float, step: float) -> bool:
    ratio = value / step
    return abs(ratio - round(ratio)) < 1e-9 * max(1.0, ratio)


@dataclass(frozen=True)
class SimConfig:
    """Time grid of a run.

    Parameters
    ----------
    duration : float
        Length of a run in s (paper: 50 s).
    sample_time : float
        Logging and V2V message period in s (paper: 0.1 s, so a 50 s run has 501 samples).
    timestep : float
        MuJoCo physics time step in s; the controller period must be a whole number of steps.
    """

    duration: float = 50.0
    sample_time: float = 0.1
    timestep: float = 0.005

    def __post_init__(self) -> None:
        _check_positive("sim.duration", self.duration)
        _check_positive("sim.sample_time", self.sample_time)
        _check_positive("sim.timestep", self.timestep)
        if not _is_multiple(self.duration, self.sample_time):
            raise ConfigError(
                f"sim.duration ({self.duration} s) must be a whole number of sample times ({self.sample_time} s)"
            )

    @property
    def samples(self) -> int:
        """Number of logged samples, both ends included (501 for 50 s at 0.1 s)."""
        return int(round(self.duration / self.sample_time)) + 1


@dataclass(frozen=True)
class ReferenceConfig:
    """qbot1's desired speed: band-limited white noise (see :mod:`qbot_lab.signals`).

    Parameters
    ----------
    amplitude : float
        Maximum absolute desired speed in m/s (paper: 0.15 m/s).
    period : float
        Hold period of the noise samples in s (not stated in the paper; assumed 0.5 s).
    """

    amplitude: float = 0.15
    period: float = 0.5

    def __post_init__(self) -> None:
        _check_non_negative("reference.amplitude", self.amplitude)
        _check_positive("reference.period", self.period)


@dataclass(frozen=True)
class ControllerConfig:
    """The QBot 2e's own wheel-speed loop (README of the robot model, "Controller").

    Parameters
    ----------
    rate : float
        Controller rate in Hz (the QUARC QBot 2e model runs at 100 Hz).
    kp : float
        Proportional gain in V per rad/s of wheel-speed error.
    ki : float
        Integral gain in V per rad of integrated wheel-speed error.
    """

    rate: float = 100.0
    kp: float = 0.157
    ki: float = 7.4

    def __post_init__(self) -> None:
        _check_positive("controller.rate", self.rate)
        _check_non_negative("controller.kp", self.kp)
        _check_non_negative("controller.ki", self.ki)

    @property
    def period(self) -> float:
        """Controller period in s."""
        return 1.0 / self.rate


@dataclass(frozen=True)
class PlatoonConfig:
    """The robots and how they start.

    Parameters
    ----------
    robots : int
        Number of robots in the line (paper: 3); robot i + 1 follows robot i.
    spacing : float
        Initial distance between neighbouring robot centres in m (a robot is 0.35 m across).
    """

    robots: int = 3
    spacing: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.robots, bool) or not isinstance(self.robots, int) or self.robots < 1:
            raise ConfigError(f"platoon.robots must be a positive whole number, got {self.robots!r}")
        _check_positive("platoon.spacing", self.spacing)
        if self.spacing < 0.4:
            raise ConfigError(f"platoon.spacing must be at least 0.4 m so robots do not overlap, got {self.spacing!r}")


@dataclass(frozen=True)
class FaultConfig:
    """Which fault a run carries. Only ``none`` exists until the wireless layer lands."""

    name: str = "none"

    def __post_init__(self) -> None:
        from .faults import fault_names  # local: faults imports config

        if self.name not in fault_names():
            raise ConfigError(f"unknown fault {self.name!r}; known: {', '.join(fault_names())}")


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that defines a run, apart from its seed."""

    sim: SimConfig = field(default_factory=SimConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    platoon: PlatoonConfig = field(default_factory=PlatoonConfig)
    fault: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        if not _is_multiple(self.controller.period, self.sim.timestep):
            raise ConfigError(
                f"controller period ({self.controller.period} s) must be a whole number of "
                f"sim.timestep ({self.sim.timestep} s)"
            )
        if not _is_multiple(self.sim.sample_time, self.controller.period):
            raise ConfigError(
                f"sim.sample_time ({self.sim.sample_time} s) must be a whole number of "
                f"controller periods ({self.controller.period} s)"
            )

    @property
    def substeps(self) -> int:
        """Physics steps per controller period."""
        return int(round(self.controller.period / self.sim.timestep))

    @property
    def ticks_per_sample(self) -> int:
        """Controller periods per logged sample."""
        return int(round(self.sim.sample_time / self.controller.period))

    def replace(self, **sections: Mapping[str, Any]) -> ExperimentConfig:
        """A copy with some values changed, e.g. ``cfg.replace(sim={"duration": 10.0})``."""
        return from_mapping(_merge(to_mapping(self), sections))


def _merge(base: dict, update: Mapping) -> dict:
    out = dict(base)
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def to_mapping(config: Any) -> dict:
    """The configuration as plain nested dicts (JSON- and TOML-ready)."""
    return dataclasses.asdict(config)


def from_mapping(values: Mapping[str, Any], cls: type = ExperimentConfig, prefix: str = "") -> Any:
    """Build a configuration from nested mappings, refusing unknown keys and wrong types.

    Missing keys take their defaults. Integers are accepted where floats are expected.
    """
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
        if dataclasses.is_dataclass(kind):
            kwargs[name] = from_mapping(value, kind, f"{prefix}{name}.")
        elif kind is float and isinstance(value, int) and not isinstance(value, bool):
            kwargs[name] = float(value)
        elif kind is str and not isinstance(value, str):
            raise ConfigError(f"{prefix}{name} must be a string, got {value!r}")
        else:
            kwargs[name] = value
    return cls(**kwargs)


def load_config(path) -> ExperimentConfig:
    """Read an :class:`ExperimentConfig` from a TOML file (tables ``[sim]``, ``[reference]``, ...)."""
    import tomllib
    from pathlib import Path

    path = Path(path)
    try:
        values = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"configuration file not found: {path}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"configuration file {path} is not valid TOML: {exc}") from None
    return from_mapping(values)
