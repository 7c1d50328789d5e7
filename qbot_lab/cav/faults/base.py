"""The CAV fault interface and its registry: a class draws one run's fault parameters (a JSON-ready segment) and
writes their effect into the platoon's per-step inputs (paper (4.1)-(4.3))."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from qbot_lab.errors import ConfigError

__all__ = ["CAVFault", "FaultInputs", "register", "get_fault", "fault_names", "draw_fault", "segment_inside",
           "held_values"]

_REGISTRY: dict[str, CAVFault] = {}


@dataclass
class FaultInputs:
    """Per run and integration step, what the faults change, each of shape (runs, steps + 1): the additive input
    on a link (``link_add``, m/s), the 1-based receiver of a faulty link (``link_vehicle``, 0 for none), the
    link's delay in steps (``delay_steps``), the motor constant's deviation (``motor``, V s/rad) and the 1-based
    vehicle it strikes (``motor_vehicle``, 0 for none)."""

    link_add: np.ndarray
    link_vehicle: np.ndarray
    delay_steps: np.ndarray
    motor: np.ndarray
    motor_vehicle: np.ndarray


class CAVFault:
    """One fault class. ``draw`` returns a segment (its ``name``, ``start`` and ``end`` in s, and the drawn
    values); ``act`` writes the segment's effect on run ``r`` into ``inputs`` at the steps of ``t`` (s) inside
    it (:func:`segment_inside`).
    ``holds_messages``: its receiver follows a late message (a classifier's lag-aware hypothesis applies)."""

    name: ClassVar[str]
    holds_messages: ClassVar[bool] = False
    draws_frequency: ClassVar[bool] = True  # a frequency is drawn before the class's own values

    def draw(self, config: Any, rng: np.random.Generator, frequency: float, duration: float,
             start: float) -> dict:
        raise NotImplementedError

    def segments(self, config: Any, rng: np.random.Generator) -> list[dict]:
        """A run's segments: one from the fault's onset (``fault.onset``, drawn first where it is a range) to the
        run's end, the onset recorded where it is not 0 (the switching class strings several together)."""
        low, high = config.fault.onset
        onset = float(rng.uniform(low, high)) if config.fault.draws_onset else low
        segment = draw_fault(config, self.name, rng, config.sim.duration - onset, start=onset)
        return [{**segment, "onset": onset} if onset and self.name != "none" else segment]

    def act(self, segment: dict, t: np.ndarray, inputs: FaultInputs, r: int, platoon: Any) -> None:
        raise NotImplementedError


def register(cls: type[CAVFault]) -> type[CAVFault]:
    """Register a fault class under its ``name`` (a class decorator)."""
    _REGISTRY[cls.name] = cls()
    return cls


def fault_names() -> tuple[str, ...]:
    """The registered classes, in registration order."""
    return tuple(_REGISTRY)


def get_fault(name: str) -> CAVFault:
    """The registered class ``name``; refuses any other name."""
    if name not in _REGISTRY:
        raise ConfigError(f"unknown fault {name!r} for the CAV platoon; known: {', '.join(_REGISTRY)}")
    return _REGISTRY[name]


def draw_fault(config: Any, name: str, rng: np.random.Generator, duration: float, start: float = 0.0) -> dict:
    """The drawn parameters of one fault (class ``name``) over ``duration`` s starting at ``start``."""
    fault = get_fault(name)
    if not fault.draws_frequency:
        return fault.draw(config, rng, 0.0, duration, start)
    frequency = float(rng.uniform(*config.fault.frequency))
    return fault.draw(config, rng, frequency, duration, start)


def segment_inside(segment: dict, t: np.ndarray) -> np.ndarray:
    """Times of ``t`` within a segment; the run's last segment includes the run's last instant."""
    return (t >= segment["start"]) & ((t < segment["end"]) | (segment["end"] >= t[-1]))


def held_values(segment: dict, t: np.ndarray) -> np.ndarray:
    """A segment's held noise at times ``t`` (zero outside the segment)."""
    values = np.asarray(segment["values"])
    period = 1.0 / segment["frequency"]
    index = np.clip(np.floor((t - segment["start"]) / period + 1e-9).astype(int), 0, len(values) - 1)
    return np.where(segment_inside(segment, t), values[index], 0.0)
