"""Configuration of the linear CAV platoon (paper Sections 6.1-6.2, 7): validated frozen dataclasses, TOML-ready.

Where the paper is silent we choose, and say so here: the FDI signal's maximum (3 m/s, for the paper's "unit
variance" band-limited noise), the motor-constant deviation's maximum (50 % of C: a unit-variance deviation would
reverse the motor), the delay range (1-3 s, as the QBot experiment's) and the fault signals' frequency band
(0.02-1 Hz, as the QBot experiment's).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from qbot_lab.config import (check_choices, check_positive, check_range, from_mapping, is_multiple, merge, onset_pair,
                             to_mapping)
from qbot_lab.errors import ConfigError

__all__ = ["CAVConfig"]


@dataclass(frozen=True)
class CAVSimConfig:
    """Run length (s), sampling time of the recorded speeds (s) and integration step (s)."""

    duration: float = 50.0
    sample_time: float = 0.1
    step: float = 0.01

    def __post_init__(self) -> None:
        for name in ("duration", "sample_time", "step"):
            check_positive(f"sim.{name}", getattr(self, name))
        if not is_multiple(self.sample_time, self.step) or not is_multiple(self.duration, self.sample_time):
            raise ConfigError("sim.sample_time must be a whole number of sim.step, sim.duration of sample_time")


@dataclass(frozen=True)
class CAVReferenceConfig:
    """The leader's desired speed: band-limited white noise of maximum ``amplitude`` (m/s), hold period drawn
    per run from ``period`` (s) (paper: 30 m/s, 1-50 s)."""

    amplitude: float = 30.0
    period: tuple[float, float] = (1.0, 50.0)

    def __post_init__(self) -> None:
        check_positive("reference.amplitude", self.amplitude)
        check_range("reference.period", self.period, strict=True)


@dataclass(frozen=True)
class CAVPlatoonConfig:
    """Vehicle models by position (paper: 1, 2, 1, 3, 2) and the initial spacing (m, for replays)."""

    models: tuple[int, ...] = (1, 2, 1, 3, 2)
    spacing: float = 20.0

    def __post_init__(self) -> None:
        if len(self.models) < 3 or any(m not in (1, 2, 3) for m in self.models):
            raise ConfigError(f"platoon.models must list at least 3 models, each 1, 2 or 3; got {list(self.models)}")
        check_positive("platoon.spacing", self.spacing)


@dataclass(frozen=True)
class CAVFaultConfig:
    """The fault of a run.

    ``motor_vehicle``: the vehicle whose motor constant becomes ``motor_loss * C + delta`` (4.1), ``delta``
    band-limited with maximum ``motor_amplitude * C`` (must be a model-2 vehicle). ``fdi_senders``,
    ``delay_senders``: vehicles whose V2V message to their follower may be corrupted (4.2) or delayed (4.3), one
    drawn per run. ``fdi_amplitude`` in m/s, ``delay`` in s, ``frequency`` (Hz) of the fault signals.
    ``switching``: ``switching_sequence`` classes for ``switching_segment`` s each (Section 7: 50 s).
    ``onset``: when the fault begins (s), one value or a ``[low, high]`` range drawn per run (default 0: from the
    start, as in the paper); before it the run is healthy.
    """

    name: str = "none"
    frequency: tuple[float, float] = (0.02, 1.0)
    onset: tuple[float, float] | float = field(default=(0.0, 0.0), metadata={"omit_default": True})
    motor_vehicle: int = 2
    motor_loss: float = 0.8
    motor_amplitude: float = 0.5
    fdi_amplitude: float = 3.0
    fdi_senders: tuple[int, ...] = (2, 3, 4)
    delay: tuple[float, float] = (1.0, 3.0)
    delay_senders: tuple[int, ...] = (2, 3, 4)
    switching_sequence: tuple[str, ...] = ("motor", "fdi", "delay")
    switching_segment: float = 50.0

    def __post_init__(self) -> None:
        from qbot_lab.cav.faults import fault_names, get_fault

        get_fault(self.name)  # a registered class (cav/faults/), or one line naming the known ones
        object.__setattr__(self, "onset", onset_pair(self.onset))
        if self.onset != (0.0, 0.0) and self.name == "switching":
            raise ConfigError("fault.onset: switching runs string their own segments from t = 0")
        check_range("fault.frequency", self.frequency, strict=True)
        check_range("fault.delay", self.delay, strict=True)
        for name in ("motor_loss", "motor_amplitude", "fdi_amplitude", "switching_segment"):
            check_positive(f"fault.{name}", getattr(self, name))
        if self.motor_amplitude >= self.motor_loss:
            raise ConfigError("fault.motor_amplitude must stay below fault.motor_loss (the motor would reverse)")
        check_choices("fault.fdi_senders", self.fdi_senders)
        check_choices("fault.delay_senders", self.delay_senders)
        segments = [c for c in fault_names() if c not in ("none", "switching")]
        bad = [c for c in self.switching_sequence if c not in segments]
        if bad or not self.switching_sequence:
            raise ConfigError(f"fault.switching_sequence must list {', '.join(segments)}; got {bad or '[]'}")


    @property
    def draws_onset(self) -> bool:
        """Whether each run draws its onset (a range; one fixed value is not drawn, so runs keep their bits)."""
        return self.onset[0] != self.onset[1]


@dataclass(frozen=True)
class CAVConfig:
    """Everything that defines a CAV run, apart from its seed."""

    sim: CAVSimConfig = field(default_factory=CAVSimConfig)
    reference: CAVReferenceConfig = field(default_factory=CAVReferenceConfig)
    platoon: CAVPlatoonConfig = field(default_factory=CAVPlatoonConfig)
    fault: CAVFaultConfig = field(default_factory=CAVFaultConfig)

    def __post_init__(self) -> None:
        n, fault = len(self.platoon.models), self.fault
        if not 1 <= fault.motor_vehicle <= n or self.platoon.models[fault.motor_vehicle - 1] != 2:
            raise ConfigError(f"fault.motor_vehicle {fault.motor_vehicle} must be a model-2 (electric powertrain) "
                              f"vehicle of the platoon {list(self.platoon.models)}")
        for name in ("fdi_senders", "delay_senders"):
            if max(getattr(fault, name)) >= n:
                raise ConfigError(f"fault.{name} names vehicle {max(getattr(fault, name))}, which has no follower "
                                  f"in a platoon of {n}")
        if fault.onset[1] >= self.sim.duration:
            raise ConfigError(f"fault.onset reaches {fault.onset[1]} s, not before the run's end "
                              f"({self.sim.duration} s)")
        longest = fault.switching_segment if fault.name == "switching" else self.sim.duration
        if fault.delay[1] >= longest:
            raise ConfigError(f"fault.delay reaches {fault.delay[1]} s, not shorter than {longest} s")

    def replace(self, **sections: Mapping[str, Any]) -> CAVConfig:
        """A copy with some values changed, e.g. ``cfg.replace(fault={"name": "fdi"})``."""
        return from_mapping(merge(to_mapping(self), sections), CAVConfig)
