"""Fault classes, registered by name: a new class is a new registered object, not an ``if`` in the loop.

A fault class turns a run's random stream into a :class:`FaultRealization`: the drawn parameters (written into
the run's metadata) and the fault's :class:`FaultEffects` on the run's time grids, which the experiment applies:
added wheel commands (motor faults), added message payloads (FDI), extra message delays (delay) and dropped
messages (loss). The paper's classes (Section 8.1-8.3): ``motor``, ``fdi``, ``delay``, and ``none``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .signals import band_limited_noise

if TYPE_CHECKING:
    from .config import ExperimentConfig

__all__ = [
    "TimeGrid",
    "FaultEffects",
    "FaultRealization",
    "Fault",
    "register",
    "fault_names",
    "get_fault",
    "link_name",
]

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
    link_delay : ndarray, shape (links, K)
        Extra delay of the message each link sends at each sample, in s.
    link_drop : ndarray of bool, shape (links, K)
        True where a link's message is lost.
    """

    wheel_offset: np.ndarray
    payload_offset: np.ndarray
    link_delay: np.ndarray
    link_drop: np.ndarray

    @classmethod
    def none(cls, grid: TimeGrid) -> FaultEffects:
        """No effect at all."""
        links, samples = grid.robots - 1, len(grid.samples)
        return cls(
            wheel_offset=np.zeros((len(grid.ticks), grid.robots, 2)),
            payload_offset=np.zeros((links, samples)),
            link_delay=np.zeros((links, samples)),
            link_drop=np.zeros((links, samples), dtype=bool),
        )


@dataclass
class FaultRealization:
    """One run's fault: JSON-ready parameters for the metadata, and the effects for the simulation."""

    params: dict[str, Any]
    effects: FaultEffects = field(repr=False)


class Fault:
    """A fault class: subclass, set ``name``, implement :meth:`realize`, decorate with :func:`register`."""

    name: ClassVar[str]

    def realize(self, rng: np.random.Generator, config: ExperimentConfig, grid: TimeGrid) -> FaultRealization:
        """Draw this run's fault (location, frequency, amplitude, delay, signal) from ``rng``."""
        raise NotImplementedError


def register(cls: type[Fault]) -> type[Fault]:
    """Class decorator: make a fault class available by its ``name``."""
    if cls.name in _REGISTRY:
        raise ValueError(f"fault {cls.name!r} is registered already")
    _REGISTRY[cls.name] = cls
    return cls


def fault_names() -> tuple[str, ...]:
    """Names of the registered fault classes, in registration order."""
    return tuple(_REGISTRY)


def get_fault(name: str) -> Fault:
    """A fresh instance of the fault class ``name``."""
    try:
        return _REGISTRY[name]()
    except KeyError:
        raise KeyError(f"unknown fault {name!r}; known: {', '.join(_REGISTRY)}") from None


def _draw_frequency(rng: np.random.Generator, config: ExperimentConfig) -> float:
    low, high = config.fault.frequency
    return float(rng.uniform(low, high))


def _noise(rng: np.random.Generator, config: ExperimentConfig, frequency: float, amplitude: float):
    return band_limited_noise(rng, duration=config.sim.duration, amplitude=amplitude, period=1.0 / frequency)


def _noise_at(rng: np.random.Generator, config: ExperimentConfig, choices, amplitude: float):
    """Draw where a noise fault sits, its frequency and its signal (in that order, from ``rng``)."""
    where = int(rng.choice(choices))
    frequency = _draw_frequency(rng, config)
    return where, frequency, _noise(rng, config, frequency, amplitude)


@register
class NoFault(Fault):
    """The healthy platoon."""

    name = "none"

    def realize(self, rng, config, grid):
        return FaultRealization(params={}, effects=FaultEffects.none(grid))


@register
class MotorFault(Fault):
    """Band-limited noise added to the right wheel's command of one robot (paper 8.1): it turns the robot."""

    name = "motor"

    def realize(self, rng, config, grid):
        settings = config.fault.motor
        robot, frequency, signal = _noise_at(rng, config, settings.robots, settings.amplitude)
        effects = FaultEffects.none(grid)
        effects.wheel_offset[:, robot - 1, 1] = signal(grid.ticks)
        params = {"location": f"qbot{robot}", "robot": robot, "wheel": "right", "frequency": frequency,
                  "amplitude": settings.amplitude}
        return FaultRealization(params=params, effects=effects)


@register
class FdiFault(Fault):
    """False data injection: band-limited noise added to the payload of one V2V link (paper 8.2, (4.2))."""

    name = "fdi"

    def realize(self, rng, config, grid):
        settings = config.fault.fdi
        link, frequency, signal = _noise_at(rng, config, settings.links, settings.amplitude)
        effects = FaultEffects.none(grid)
        effects.payload_offset[link - 1] = signal(grid.samples)
        params = {"location": link_name(link), "link": link, "frequency": frequency,
                  "amplitude": settings.amplitude}
        return FaultRealization(params=params, effects=effects)


@register
class DelayFault(Fault):
    """Messages on one V2V link held back (paper 8.3, (4.3)): a constant delay, or one that varies in time."""

    name = "delay"

    def realize(self, rng, config, grid):
        settings = config.fault.delay
        link = int(rng.choice(settings.links))
        low, high = settings.delay
        effects = FaultEffects.none(grid)
        params: dict[str, Any] = {"location": link_name(link), "link": link, "mode": settings.mode}
        if settings.mode == "constant":
            delay = float(rng.uniform(low, high))
            effects.link_delay[link - 1] = delay
            params["delay"] = delay
        else:
            frequency = _draw_frequency(rng, config)
            wander = _noise(rng, config, frequency, 1.0)(grid.samples)
            effects.link_delay[link - 1] = low + (high - low) * 0.5 * (1.0 + wander)
            params.update(delay_range=[low, high], frequency=frequency)
        return FaultRealization(params=params, effects=effects)


@register
class DosFault(Fault):
    """Denial of service: messages on one V2V link lost in bursts (a Gilbert two-state chain per message).

    The fourth class, added after the paper's three to show a class joining a trained model (paper Section 6).
    """

    name = "dos"

    def realize(self, rng, config, grid):
        settings = config.fault.dos
        link = int(rng.choice(settings.links))
        burst, gap = float(rng.uniform(*settings.burst)), float(rng.uniform(*settings.gap))
        period = config.sim.sample_time
        leave_burst, enter_burst = min(1.0, period / burst), min(1.0, period / gap)
        draws = rng.random(len(grid.samples))
        dropped = np.zeros(len(grid.samples), dtype=bool)
        state = False
        for k, u in enumerate(draws):
            state = (u >= leave_burst) if state else (u < enter_burst)
            dropped[k] = state
        effects = FaultEffects.none(grid)
        effects.link_drop[link - 1] = dropped
        params = {"location": link_name(link), "link": link, "mean_burst": burst, "mean_gap": gap,
                  "dropped_fraction": float(dropped.mean())}
        return FaultRealization(params=params, effects=effects)


@register
class SwitchingFault(Fault):
    """The fault class changes every segment (paper Sections 7 and 8.4: 90 s each of motor, FDI, delay)."""

    name = "switching"

    def realize(self, rng, config, grid):
        settings = config.fault.switching
        effects = FaultEffects.none(grid)
        segments = []
        for index, label in enumerate(_cycle(settings.sequence, config.sim.duration, settings.segment)):
            start, end = index * settings.segment, min((index + 1) * settings.segment, config.sim.duration)
            part = get_fault(label).realize(rng.spawn(1)[0], config, grid)
            ticks = (grid.ticks >= start) & (grid.ticks < end)
            sent = (grid.samples >= start) & (grid.samples < end)
            effects.wheel_offset[ticks] = part.effects.wheel_offset[ticks]
            effects.payload_offset[:, sent] = part.effects.payload_offset[:, sent]
            effects.link_delay[:, sent] = part.effects.link_delay[:, sent]
            effects.link_drop[:, sent] = part.effects.link_drop[:, sent]
            segments.append({"start": start, "end": end, "name": label, **part.params})
        return FaultRealization(params={"segments": segments}, effects=effects)


def _cycle(sequence, duration: float, segment: float) -> list[str]:
    count = int(np.ceil(duration / segment - 1e-9))
    return [sequence[i % len(sequence)] for i in range(count)]
