"""What a fault class is, the registry that holds them, and the ``[fault]`` configuration built from it.

A fault class turns a run's random stream into a :class:`FaultRealization`: the drawn parameters (written into
the run's metadata) and the fault's :class:`FaultEffects` on the run's time grids, which the experiment applies:
added wheel commands (motor faults), scaled motor constants (a torque loss), falsified message payloads (FDI and
the message attacks), extra message delays (delay) and dropped messages (loss). A class owns its settings: a
frozen dataclass ``Settings`` read from the TOML table ``[fault.<name>]`` and checked against the rest of the
configuration by :meth:`Fault.check`. Registering the class (:func:`register`) is all it takes to make it a choice
of ``--fault``, a TOML table and a dataset class.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from qbot_lab.config import check_loss, check_range, from_mapping, onset_pair, to_mapping
from qbot_lab.errors import ConfigError
from qbot_lab.signals import band_limited_noise

if TYPE_CHECKING:
    from qbot_lab.sim.config import ExperimentConfig

__all__ = ["TimeGrid", "FaultEffects", "FaultRealization", "Fault", "LinkAttack", "WheelLoss", "FaultConfig",
           "register", "unregister", "fault_names", "fault_settings", "get_fault", "link_name", "check_robots",
           "check_links", "check_loss", "noise_at", "draw_frequency", "noise", "draw_onset", "from_onset",
           "first_sample"]

_REGISTRY: dict[str, type[Fault]] = {}


def link_name(link: int) -> str:
    """Name of V2V link ``link`` (1-based): link 1 carries qbot1's speed to qbot2."""
    return f"qbot{link}->qbot{link + 1}"


@dataclass(frozen=True)
class TimeGrid:
    """The time grids of one run.

    Attributes
    ----------
    samples : ndarray, shape (K,)
        Logging and message times in s.
    ticks : ndarray, shape (T,)
        Controller tick times in s, ``T = (K - 1) * ticks_per_sample``.
    robots : int
        Number of robots (links = robots - 1).
    """

    samples: np.ndarray
    ticks: np.ndarray
    robots: int

    @classmethod
    def of(cls, config: ExperimentConfig) -> TimeGrid:
        """The grids of a run with this configuration."""
        samples = np.arange(config.sim.samples) * config.sim.sample_time
        ticks = np.arange((config.sim.samples - 1) * config.ticks_per_sample) * config.controller.period
        return cls(samples=samples, ticks=ticks, robots=config.platoon.robots)


@dataclass
class FaultEffects:
    """What a fault does to one run, on its time grids (zeros where it does nothing).

    Attributes
    ----------
    wheel_offset : ndarray, shape (T, robots, 2)
        Added to each wheel's speed command (left, right) at each controller tick, in m/s.
    payload_offset : ndarray, shape (links, K)
        Added to the speed carried by the message each link sends at each sample, in m/s.
    payload_gain : ndarray, shape (links, K)
        Multiplies the sender's speed that message carries (1: as measured; 0: the offset alone).
    payload_source : ndarray of int, shape (links, K)
        The sample whose measured speed of the sender that message carries (its own sample, or an earlier one:
        a stale or replayed value). A message carries ``gain * v_sender[source] + offset``.
    motor_gain : ndarray, shape (robots, 2, K)
        Multiplies each wheel's (left, right) motor constant from each sample on (1: intact; below 1: a torque
        loss).
    encoder_gain : ndarray, shape (robots, 2, K)
        Counts each wheel's encoder reads per true count, from each sample on (1: exact; below 1: lost counts).
    link_delay : ndarray, shape (links, K)
        Extra delay of the message each link sends at each sample, in s.
    link_drop : ndarray of bool, shape (links, K)
        True where a link's message is lost.
    """

    wheel_offset: np.ndarray
    payload_offset: np.ndarray
    link_delay: np.ndarray
    link_drop: np.ndarray
    payload_gain: np.ndarray
    payload_source: np.ndarray
    motor_gain: np.ndarray
    encoder_gain: np.ndarray

    #: Effects on the controller-tick grid (time on their first axis); the others are per message (last axis).
    ON_TICKS: ClassVar[tuple[str, ...]] = ("wheel_offset",)

    @classmethod
    def none(cls, grid: TimeGrid) -> FaultEffects:
        """No effect at all."""
        links, samples = grid.robots - 1, len(grid.samples)
        return cls(
            wheel_offset=np.zeros((len(grid.ticks), grid.robots, 2)),
            payload_offset=np.zeros((links, samples)),
            link_delay=np.zeros((links, samples)),
            link_drop=np.zeros((links, samples), dtype=bool),
            payload_gain=np.ones((links, samples)),
            payload_source=np.tile(np.arange(samples), (links, 1)),
            motor_gain=np.ones((grid.robots, 2, samples)),
            encoder_gain=np.ones((grid.robots, 2, samples)),
        )

    def splice(self, other: FaultEffects, ticks: np.ndarray, sent: np.ndarray) -> None:
        """Take ``other``'s effects at the controller ticks ``ticks`` and the messages ``sent`` (boolean masks)."""
        for item in dataclasses.fields(self):
            mine, theirs = getattr(self, item.name), getattr(other, item.name)
            if item.name in self.ON_TICKS:
                mine[ticks] = theirs[ticks]
            else:
                mine[..., sent] = theirs[..., sent]


@dataclass
class FaultRealization:
    """One run's fault: JSON-ready parameters for the metadata, and the effects for the simulation."""

    params: dict[str, Any]
    effects: FaultEffects = field(repr=False)


class Fault:
    """A fault class: subclass, set ``name`` (and ``Settings``, a frozen dataclass of its TOML table, if it has
    settings), implement :meth:`realize` (and :meth:`check`, if its settings depend on other sections),
    decorate with :func:`register`.

    ``holds_messages``: the fault holds V2V messages back in time (an expert's lag-aware operator is for it).
    ``drops_messages``: the fault loses V2V messages, so receivers hold old ones (an expert's operator on held
    speeds is for it, :mod:`qbot_lab.diagnosis.operators.holds`).
    ``table_at_defaults``: a configuration writes the class' table even at its defaults; a class added after
    datasets were written (the fault zoo) says False, so that their configurations, digests and runs read as
    before.
    """

    name: ClassVar[str]
    Settings: ClassVar[type | None] = None
    holds_messages: ClassVar[bool] = False
    drops_messages: ClassVar[bool] = False
    table_at_defaults: ClassVar[bool] = True

    def realize(self, rng: np.random.Generator, config: ExperimentConfig, grid: TimeGrid) -> FaultRealization:
        """Draw this run's fault (location, frequency, amplitude, delay, signal) from ``rng``."""
        raise NotImplementedError

    def check(self, config: ExperimentConfig, span: float) -> None:
        """Refuse settings that do not fit the rest of ``config``; the fault acts for ``span`` s (the run, or a
        switching segment). Raise :class:`~qbot_lab.errors.ConfigError`."""


class LinkAttack(Fault):
    """A message attack of the fault zoo on one V2V link, drawn per run from its settings' ``links``: implement
    :meth:`falsify`. Settings with a ``start`` range (s) are the attacks that need a past to work on (stale,
    replay, stop): the attack begins at a time drawn from it, which the run records as its ``onset``."""

    table_at_defaults = False

    def realize(self, rng, config, grid):
        settings = getattr(config.fault, self.name)
        link = int(rng.choice(settings.links))
        effects = FaultEffects.none(grid)
        params: dict[str, Any] = {"location": link_name(link), "link": link}
        start = getattr(settings, "start", None)
        if start is not None:
            params["onset"] = float(rng.uniform(*start))
        params.update(self.falsify(rng, config, grid, effects, link - 1, params.get("onset", 0.0)))
        return FaultRealization(params=params, effects=effects)

    def falsify(self, rng: np.random.Generator, config: ExperimentConfig, grid: TimeGrid, effects: FaultEffects,
                link: int, start: float) -> dict[str, Any]:
        """Write the attack on link index ``link`` (0-based) from ``start`` (s) into ``effects``; return the drawn
        parameters for the metadata."""
        raise NotImplementedError

    def check(self, config, span):
        settings = getattr(config.fault, self.name)
        check_links(f"fault.{self.name}.links", settings.links, config)
        start = getattr(settings, "start", None)
        if start is not None and start[1] >= span:
            raise ConfigError(f"fault.{self.name}.start reaches {start[1]} s, not before the end of the {span} s "
                              f"it acts for (the run, or a switching segment)")


class WheelLoss(Fault):
    """A physical fault of the fault zoo on one wheel of one robot: the robot (from its settings' ``robots``), the
    wheel and the ``loss`` (a fraction, from its settings' range) drawn per run, and the wheel's entry of the
    :class:`FaultEffects` field ``effect`` set to 1 - ``loss`` (from the run's onset on)."""

    effect: ClassVar[str]
    table_at_defaults = False

    def realize(self, rng, config, grid):
        settings = getattr(config.fault, self.name)
        robot = int(rng.choice(settings.robots))
        wheel = int(rng.integers(2))
        loss = float(rng.uniform(*settings.loss))
        effects = FaultEffects.none(grid)
        getattr(effects, self.effect)[robot - 1, wheel] = 1.0 - loss
        params = {"location": f"qbot{robot}", "robot": robot, "wheel": ("left", "right")[wheel], "loss": loss}
        return FaultRealization(params=params, effects=effects)

    def check(self, config, span):
        check_robots(f"fault.{self.name}.robots", getattr(config.fault, self.name).robots, config)


def first_sample(grid: TimeGrid, time: float) -> int:
    """Index of the first sample at or after ``time`` (s)."""
    return int(np.searchsorted(grid.samples, time - 1e-9))


def register(cls: type[Fault]) -> type[Fault]:
    """Class decorator: make a fault class available by its ``name``."""
    if cls.name in _REGISTRY:
        raise ValueError(f"fault {cls.name!r} is registered already")
    if cls.name in _HEAD_KEYS:
        raise ValueError(f"fault name {cls.name!r} is taken by a [fault] key")
    _REGISTRY[cls.name] = cls
    return cls


def unregister(name: str) -> None:
    """Remove fault class ``name`` from the registry (a plug-in or a test that is done with it)."""
    _REGISTRY.pop(name, None)


def fault_names() -> tuple[str, ...]:
    """Names of the registered fault classes, in registration order."""
    return tuple(_REGISTRY)


def get_fault(name: str) -> Fault:
    """A fresh instance of the fault class ``name``."""
    try:
        return _REGISTRY[name]()
    except KeyError:
        raise KeyError(f"unknown fault {name!r}; known: {', '.join(_REGISTRY)}") from None


def check_robots(key: str, robots: tuple[int, ...], config: ExperimentConfig) -> None:
    """Refuse a ``[fault.*]`` list ``key`` of robots beyond the platoon's."""
    _check_within(key, robots, config.platoon.robots, config)


def check_links(key: str, links: tuple[int, ...], config: ExperimentConfig) -> None:
    """Refuse a ``[fault.*]`` list ``key`` of links beyond the platoon's (a platoon of R robots has R - 1)."""
    _check_within(key, links, config.platoon.robots - 1, config)


def _check_within(key: str, values: tuple[int, ...], have: int, config: ExperimentConfig) -> None:
    if max(values) > have:
        raise ConfigError(f"{key} names {max(values)}, but a platoon of {config.platoon.robots} has only {have}")


def draw_frequency(rng: np.random.Generator, config: ExperimentConfig) -> float:
    """A fault signal's frequency in Hz, uniform over ``fault.frequency``."""
    low, high = config.fault.frequency
    return float(rng.uniform(low, high))


def noise(rng: np.random.Generator, config: ExperimentConfig, frequency: float, amplitude: float):
    """Band-limited noise over the run, held for 1 / ``frequency`` s, of maximum ``amplitude``."""
    return band_limited_noise(rng, duration=config.sim.duration, amplitude=amplitude, period=1.0 / frequency)


def noise_at(rng: np.random.Generator, config: ExperimentConfig, choices, amplitude: float):
    """Draw where a noise fault sits, its frequency and its signal (in that order, from ``rng``)."""
    where = int(rng.choice(choices))
    frequency = draw_frequency(rng, config)
    return where, frequency, noise(rng, config, frequency, amplitude)


@dataclass(frozen=True)
class _Head:
    """The ``[fault]`` keys that are not a class's table, typed for :func:`~qbot_lab.config.from_mapping`."""

    name: str = "none"
    frequency: tuple[float, float] = (0.02, 1.0)
    onset: tuple[float, float] = (0.0, 0.0)


#: The ``[fault]`` keys that are not a class's table.
_HEAD_KEYS = tuple(f.name for f in dataclasses.fields(_Head))


def draw_onset(rng: np.random.Generator, config: ExperimentConfig) -> float:
    """A fault's onset in s: ``fault.onset`` where it is one value, else uniform over its range (a draw only
    then, so runs without a range keep their bits)."""
    low, high = config.fault.onset
    return float(low) if low == high else float(rng.uniform(low, high))


def from_onset(effects: FaultEffects, grid: TimeGrid, onset: float) -> FaultEffects:
    """``effects`` with nothing before ``onset`` (s): the wheel commands of earlier ticks and the messages sent
    earlier are left as they are without the fault."""
    if onset > 0.0:
        effects.splice(FaultEffects.none(grid), grid.ticks < onset - 1e-9, grid.samples < onset - 1e-9)
    return effects


class FaultConfig:
    """Which fault a run carries (``[fault]``), and how each fault class is drawn (``[fault.<name>]``).

    Parameters
    ----------
    name : str
        A registered fault class (``none``, ``motor``, ``fdi``, ``delay``, ...).
    frequency : tuple of float
        Range in Hz of the fault signal's frequency, drawn uniformly per run (paper: 0.02 to 1 Hz); the noise
        is held for 1 / frequency s.
    onset : float or tuple of float
        When the fault begins, in s: one value, or a range drawn uniformly per run (default 0: from the start, as
        in the paper). Before it the run is healthy; the run records it (``meta["fault"]["onset"]``).
    **sections
        Settings of registered fault classes by name (their ``Settings`` dataclass); missing ones take their
        defaults. Read one as an attribute: ``config.fault.delay.delay``.
    """

    def __init__(self, name: str = _Head.name, frequency: tuple[float, float] = _Head.frequency,
                 onset: float | tuple[float, float] = _Head.onset, **sections: Any):
        if name not in _REGISTRY:
            raise ConfigError(f"unknown fault {name!r}; known: {', '.join(_REGISTRY)}")
        check_range("fault.frequency", frequency, strict=True)
        onset = onset_pair(onset)
        tables = fault_settings()
        unknown = sorted(set(sections) - set(tables))
        if unknown:
            raise ConfigError(f"unknown configuration key fault.{unknown[0]!r}; known: "
                              f"{', '.join(sorted([*_HEAD_KEYS, *tables]))}")
        values = {key: sections.get(key) or kind() for key, kind in tables.items()}
        for key, value in values.items():
            if not isinstance(value, tables[key]):
                raise ConfigError(f"fault.{key} must be a {tables[key].__name__}, got {value!r}")
        object.__setattr__(self, "_values", {"name": name, "frequency": tuple(frequency), "onset": onset, **values})

    def __getattr__(self, key: str) -> Any:
        try:
            return object.__getattribute__(self, "_values")[key]
        except KeyError:
            raise AttributeError(f"no fault setting {key!r}") from None

    def __setattr__(self, key: str, value: Any) -> None:
        raise dataclasses.FrozenInstanceError(f"cannot assign to field {key!r}")

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FaultConfig) and self._values == other._values

    def __hash__(self) -> int:
        return hash(tuple(self._values.items()))

    def __repr__(self) -> str:
        return "FaultConfig(" + ", ".join(f"{k}={v!r}" for k, v in self._values.items()) + ")"

    def check(self, config: ExperimentConfig, span: float) -> None:
        """The running class' checks against the rest of ``config`` (it acts for ``span`` s)."""
        if self.onset[1] >= config.sim.duration:
            raise ConfigError(f"fault.onset reaches {self.onset[1]} s, not before the run's end "
                              f"({config.sim.duration} s)")
        get_fault(self.name).check(config, span)

    def to_mapping(self) -> dict:
        """JSON- and TOML-ready values: ``name``, ``frequency``, ``onset`` (only where it is not 0, so that the
        configurations of runs faulty from the start read as before onsets existed), then one table per fault
        class with settings (a zoo class' only where it departs from its defaults)."""
        return {key: (list(value) if key in ("frequency", "onset") else value if key == "name" else to_mapping(value))
                for key, value in self._values.items() if self._written(key, value)}

    @staticmethod
    def _written(key: str, value: Any) -> bool:
        """Whether :meth:`to_mapping` writes ``key``: not a zero onset, nor a zoo class' table at its defaults."""
        if key == "onset":
            return value != (0.0, 0.0)
        kind = _REGISTRY.get(key)
        return kind is None or kind.table_at_defaults or value != kind.Settings()

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], prefix: str = "fault.") -> FaultConfig:
        """Read ``[fault]`` and its ``[fault.<name>]`` tables, refusing unknown keys and wrong types."""
        if not isinstance(values, Mapping):
            raise ConfigError(f"{prefix.rstrip('.')} must be a table, got {values!r}")
        tables = fault_settings()
        unknown = sorted(set(values) - {*_HEAD_KEYS, *tables})
        if unknown:
            raise ConfigError(f"unknown configuration key {prefix}{unknown[0]!r}; known: "
                              f"{', '.join(sorted([*_HEAD_KEYS, *tables]))}")
        head = {k: v for k, v in values.items() if k not in tables}
        if "onset" in head and not isinstance(head["onset"], (list, tuple)):  # one value: from then on
            head["onset"] = [head["onset"], head["onset"]]
        head = from_mapping(head, _Head, prefix)
        sections = {k: from_mapping(v, tables[k], f"{prefix}{k}.") for k, v in values.items() if k in tables}
        return cls(head.name, head.frequency, head.onset, **sections)


def fault_settings() -> dict[str, type]:
    """The settings dataclass of every registered class that has one, in registration order."""
    return {name: kind.Settings for name, kind in _REGISTRY.items() if kind.Settings is not None}
