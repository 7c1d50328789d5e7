"""Validated, frozen configuration of one experiment: the one place for every default number.

Physical constants of the robot (masses, motor constants, geometry) live in the MJCF file
``assets/mjcf/qbot2e/qbot2e.xml``; everything else that a user may change lives here.
"""

from __future__ import annotations

import dataclasses
import json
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
    "MotorFaultConfig",
    "FdiFaultConfig",
    "DelayFaultConfig",
    "DosFaultConfig",
    "SwitchingFaultConfig",
    "FaultConfig",
    "ChannelConfig",
    "ToleranceConfig",
    "ExperimentConfig",
    "from_mapping",
    "to_mapping",
    "load_config",
    "read_toml",
]


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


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
    spacing: float = 3.0

    def __post_init__(self) -> None:
        if isinstance(self.robots, bool) or not isinstance(self.robots, int) or self.robots < 1:
            raise ConfigError(f"platoon.robots must be a positive whole number, got {self.robots!r}")
        _check_positive("platoon.spacing", self.spacing)
        if self.spacing < 0.4:
            raise ConfigError(f"platoon.spacing must be at least 0.4 m so robots do not overlap, got {self.spacing!r}")


def _check_range(name: str, value: tuple[float, float], low: float = 0.0, strict: bool = False) -> None:
    if len(value) != 2:
        raise ConfigError(f"{name} must be a [low, high] pair, got {list(value)!r}")
    for item in value:
        _check_finite(name, item)
    if value[0] > value[1]:
        raise ConfigError(f"{name} is reversed: {list(value)!r} (low must not exceed high)")
    if value[0] < low or (strict and value[0] <= low):
        raise ConfigError(f"{name} must lie above {low}, got {list(value)!r}")


def _check_choices(name: str, value: tuple[int, ...]) -> None:
    if not value or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in value):
        raise ConfigError(f"{name} must be a non-empty list of positive whole numbers, got {list(value)!r}")


@dataclass(frozen=True)
class MotorFaultConfig:
    """Motor (internal noise) fault: band-limited noise on one robot's right-wheel command.

    Parameters
    ----------
    amplitude : float
        Maximum absolute added wheel command in m/s (paper: 0.05 m/s).
    robots : tuple of int
        Robots (1-based) that may carry it, one drawn uniformly per run (paper: qbot2 or qbot3).
    """

    amplitude: float = 0.05
    robots: tuple[int, ...] = (2, 3)

    def __post_init__(self) -> None:
        _check_non_negative("fault.motor.amplitude", self.amplitude)
        _check_choices("fault.motor.robots", self.robots)


@dataclass(frozen=True)
class FdiFaultConfig:
    """False data injection: band-limited noise added to the speed carried on one V2V link.

    Parameters
    ----------
    amplitude : float
        Maximum absolute added speed in m/s (paper: 0.05 m/s).
    links : tuple of int
        Links that may carry it, one drawn per run; link i carries qbot i's speed to qbot i+1 (paper: 1 or 2).
    """

    amplitude: float = 0.05
    links: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        _check_non_negative("fault.fdi.amplitude", self.amplitude)
        _check_choices("fault.fdi.links", self.links)


@dataclass(frozen=True)
class DelayFaultConfig:
    """Communication delay on one V2V link.

    Parameters
    ----------
    delay : tuple of float
        Range in s from which the run's delay is drawn uniformly (paper: 1 to 3 s).
    mode : str
        ``"constant"`` (the paper's experiment) or ``"varying"``: the delay wanders over the whole range as
        band-limited noise at the run's fault frequency (the paper's simulation, (4.3)).
    links : tuple of int
        Links that may carry it, one drawn per run.
    """

    delay: tuple[float, float] = (1.0, 3.0)
    mode: str = "constant"
    links: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        _check_range("fault.delay.delay", self.delay)
        if self.mode not in ("constant", "varying"):
            raise ConfigError(f"fault.delay.mode must be 'constant' or 'varying', got {self.mode!r}")
        _check_choices("fault.delay.links", self.links)


@dataclass(frozen=True)
class DosFaultConfig:
    """Denial of service: one V2V link drops its messages in bursts (a two-state Markov chain per message).

    Parameters
    ----------
    burst : tuple of float
        Range in s of the run's mean burst length (all messages lost), drawn uniformly.
    gap : tuple of float
        Range in s of the run's mean time between bursts (messages pass), drawn uniformly.
    links : tuple of int
        Links that may carry it, one drawn per run.
    """

    burst: tuple[float, float] = (0.5, 3.0)
    gap: tuple[float, float] = (1.0, 5.0)
    links: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        _check_range("fault.dos.burst", self.burst, strict=True)
        _check_range("fault.dos.gap", self.gap, strict=True)
        _check_choices("fault.dos.links", self.links)


@dataclass(frozen=True)
class SwitchingFaultConfig:
    """A run whose fault changes class every ``segment`` s, in ``sequence`` order (paper Figs. 5 and 10).

    Each segment's fault is drawn as a run of that class would draw it.
    """

    sequence: tuple[str, ...] = ("motor", "fdi", "delay")
    segment: float = 90.0

    def __post_init__(self) -> None:
        from .faults import fault_names

        if not self.sequence or any(name not in fault_names() or name == "switching" for name in self.sequence):
            raise ConfigError(f"fault.switching.sequence must name fault classes, got {list(self.sequence)!r}")
        _check_positive("fault.switching.segment", self.segment)


@dataclass(frozen=True)
class FaultConfig:
    """Which fault a run carries, and how each fault class is drawn.

    Parameters
    ----------
    name : str
        A registered fault class (``none``, ``motor``, ``fdi``, ``delay``, ...).
    frequency : tuple of float
        Range in Hz of the fault signal's frequency, drawn uniformly per run (paper: 0.02 to 1 Hz); the noise
        is held for 1 / frequency s.
    """

    name: str = "none"
    frequency: tuple[float, float] = (0.02, 1.0)
    motor: MotorFaultConfig = field(default_factory=MotorFaultConfig)
    fdi: FdiFaultConfig = field(default_factory=FdiFaultConfig)
    delay: DelayFaultConfig = field(default_factory=DelayFaultConfig)
    dos: DosFaultConfig = field(default_factory=DosFaultConfig)
    switching: SwitchingFaultConfig = field(default_factory=SwitchingFaultConfig)

    def __post_init__(self) -> None:
        from .faults import fault_names  # local: the fault registry imports this module

        if self.name not in fault_names():
            raise ConfigError(f"unknown fault {self.name!r}; known: {', '.join(fault_names())}")
        _check_range("fault.frequency", self.frequency, strict=True)


@dataclass(frozen=True)
class ChannelConfig:
    """The V2V channel's imperfections, all off by default (a message sent at t arrives at t).

    Parameters
    ----------
    latency : float
        Constant delivery latency in s.
    jitter : float
        Extra latency drawn uniformly in [0, jitter] s per message; above the 0.1 s message period, messages
        overtake each other and the receiver discards the late ones.
    loss : float
        Probability that a message is lost.
    duplication : float
        Probability that a message is delivered a second time, up to one message period later.
    """

    latency: float = 0.0
    jitter: float = 0.0
    loss: float = 0.0
    duplication: float = 0.0

    def __post_init__(self) -> None:
        _check_non_negative("channel.latency", self.latency)
        _check_non_negative("channel.jitter", self.jitter)
        for name in ("loss", "duplication"):
            value = getattr(self, name)
            _check_finite(f"channel.{name}", value)
            if not 0.0 <= value < 1.0:
                raise ConfigError(f"channel.{name} must be a probability in [0, 1), got {value!r}")


@dataclass(frozen=True)
class ToleranceConfig:
    """Manufacturing tolerances, drawn once per run and robot from the ``robot`` stream (uniform, relative).

    Parameters
    ----------
    mass : float
        Half-width of the relative spread of each robot's masses and inertias (0.05: within 5 %).
    wheel_radius : float
        Half-width of the relative spread of each robot's wheel radius (both wheels alike).
    motor_constant : float
        Half-width of the relative spread of each motor's constant K (per wheel).
    """

    mass: float = 0.05
    wheel_radius: float = 0.005
    motor_constant: float = 0.02

    def __post_init__(self) -> None:
        for name in ("mass", "wheel_radius", "motor_constant"):
            value = getattr(self, name)
            _check_non_negative(f"tolerance.{name}", value)
            if value >= 0.5:
                raise ConfigError(f"tolerance.{name} must be below 0.5 (a relative spread), got {value!r}")


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that defines a run, apart from its seed."""

    sim: SimConfig = field(default_factory=SimConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    platoon: PlatoonConfig = field(default_factory=PlatoonConfig)
    fault: FaultConfig = field(default_factory=FaultConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    tolerance: ToleranceConfig = field(default_factory=ToleranceConfig)

    def __post_init__(self) -> None:
        # Checks that need several sections, for the fault class this configuration runs.
        robots, fault = self.platoon.robots, self.fault
        where = {"motor": ("fault.motor.robots", fault.motor.robots, robots),
                 "fdi": ("fault.fdi.links", fault.fdi.links, robots - 1),
                 "delay": ("fault.delay.links", fault.delay.links, robots - 1),
                 "dos": ("fault.dos.links", fault.dos.links, robots - 1)}.get(fault.name)
        if where is not None and max(where[1]) > where[2]:
            raise ConfigError(f"{where[0]} names {max(where[1])}, but a platoon of {robots} has only {where[2]}")
        if fault.name == "switching" and "delay" in fault.switching.sequence and \
                fault.delay.delay[1] >= fault.switching.segment:
            raise ConfigError(f"fault.delay.delay reaches {fault.delay.delay[1]} s, not shorter than a "
                              f"{fault.switching.segment} s switching segment")
        if fault.name == "delay" and fault.delay.delay[1] >= self.sim.duration:
            raise ConfigError(
                f"fault.delay.delay reaches {self.fault.delay.delay[1]} s, not shorter than the "
                f"{self.sim.duration} s run"
            )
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
    """The configuration as plain nested dicts of JSON- and TOML-ready values (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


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


def load_config(path) -> ExperimentConfig:
    """Read an :class:`ExperimentConfig` from a TOML file (tables ``[sim]``, ``[reference]``, ...)."""
    return from_mapping(read_toml(path))
