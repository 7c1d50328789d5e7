"""The CAV fault interface and its registry: a class draws one run's fault parameters (a JSON-ready segment) and
writes their effect into the platoon's per-step inputs (paper (4.1)-(4.3))."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from qbot_lab.errors import ConfigError

__all__ = ["CAVFault", "FaultInputs", "LinkAttack", "register", "get_fault", "fault_names", "draw_fault",
           "segment_inside", "held_values", "link_segment"]

_REGISTRY: dict[str, CAVFault] = {}


@dataclass
class FaultInputs:
    """Per run and integration step, what the faults change, each of shape (runs, steps + 1). On a faulty link
    into the 1-based vehicle ``link_vehicle`` (0 for none) the message reads ``link_gain`` times the sender's speed
    ``delay_steps`` steps back, plus ``link_add`` (m/s); ``forged``: that past speed goes out under a fresh
    sequence number (stale, replay), not as a late message (delay). ``motor``: the motor constant's deviation
    (V s/rad) at the 1-based vehicle ``motor_vehicle`` (0 for none)."""

    link_add: np.ndarray
    link_vehicle: np.ndarray
    delay_steps: np.ndarray
    motor: np.ndarray
    motor_vehicle: np.ndarray
    link_gain: np.ndarray
    forged: np.ndarray

    @classmethod
    def none(cls, runs: int, steps: int) -> FaultInputs:
        """Inputs of ``runs`` healthy runs of ``steps`` integration steps."""
        shape = (runs, steps + 1)
        return cls(link_add=np.zeros(shape), link_vehicle=np.zeros(shape, dtype=int),
                   delay_steps=np.zeros(shape, dtype=int), motor=np.zeros(shape),
                   motor_vehicle=np.zeros(shape, dtype=int), link_gain=np.ones(shape),
                   forged=np.zeros(shape, dtype=bool))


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
        if "onset" in segment or (onset and self.name != "none"):  # an attack that begins later records its own
            segment = {**segment, "onset": segment.get("onset", onset)}
        return [segment]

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


def link_segment(name: str, senders, rng: np.random.Generator, duration: float, start: float) -> dict:
    """A link fault's segment: the sender drawn from ``senders``, the receiver its follower."""
    sender = int(rng.choice(senders))
    return {"name": name, "location": f"vehicle{sender}->vehicle{sender + 1}", "vehicle": sender + 1,
            "start": start, "end": start + duration}


class LinkAttack(CAVFault):
    """A message attack of the fault zoo on one link, placed where FDI may strike (a sender drawn from
    ``fault.fdi_senders``), its settings in the table ``fault.<name>``; implement :meth:`falsify`. Settings with
    a ``start`` range (s) are the attacks that need a past to work on (stale, stop, replay): the attack begins
    that long after its segment's start (at the next recorded sample), and the run records it as its ``onset``."""

    draws_frequency = False

    def draw(self, config, rng, frequency, duration, start) -> dict:
        settings = getattr(config.fault, self.name)
        segment = link_segment(self.name, config.fault.fdi_senders, rng, duration, start)
        if hasattr(settings, "start"):  # on the first recorded sample at or after the drawn time
            period = config.sim.sample_time
            begins = np.ceil((start + float(rng.uniform(*settings.start))) / period - 1e-9) * period
            segment["start"] = segment["onset"] = round(float(begins), 9)
        return {**segment, **self.values(settings, config, rng, start, segment["start"])}

    def values(self, settings: Any, config: Any, rng: np.random.Generator, begins: float, start: float) -> dict:
        """The attack's drawn values, its segment beginning at ``begins`` and the attack at ``start`` (s); a
        ``values`` list stays out of the run's metadata."""
        return {}

    def act(self, segment, t, inputs, r, platoon) -> None:
        inside = segment_inside(segment, t)
        inputs.link_vehicle[r, inside] = segment["vehicle"]
        self.falsify(segment, t, inside, inputs, r)

    def falsify(self, segment: dict, t: np.ndarray, inside: np.ndarray, inputs: FaultInputs, r: int) -> None:
        """Write the attack's message into run ``r``'s ``inputs`` at the steps ``inside`` (of times ``t``, s)."""
        raise NotImplementedError
