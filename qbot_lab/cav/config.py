"""Configuration of the linear CAV platoon (paper Sections 6.1-6.2, 7): validated frozen dataclasses, TOML-ready.

Where the paper is silent we choose, and say so here: the FDI signal's maximum (3 m/s, for the paper's "unit
variance" band-limited noise), the motor-constant deviation's maximum (50 % of C: a unit-variance deviation would
reverse the motor), the delay range (1-3 s, as the QBot experiment's) and the fault signals' frequency band
(0.02-1 Hz, as the QBot experiment's).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from qbot_lab.config import (check_choices, check_positive, check_range, from_mapping, is_multiple, merge, onset_pair,
                             to_mapping)
from qbot_lab.cav.faults.bias import BiasSettings
from qbot_lab.cav.faults.random_speed import RandomSpeedSettings
from qbot_lab.cav.faults.replay import ReplaySettings
from qbot_lab.cav.faults.scaling import ScalingSettings
from qbot_lab.cav.faults.stale import StaleSettings
from qbot_lab.cav.faults.stop import StopSettings
from qbot_lab.cav.faults.torque import TorqueSettings
from qbot_lab.errors import ConfigError

__all__ = ["CAVConfig", "MAX_VEHICLES", "platoon_models", "with_members"]

#: The longest CAV platoon a configuration may hold (simulated highway platoons reach 20-50 vehicles).
MAX_VEHICLES = 100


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
        if not 3 <= len(self.models) <= MAX_VEHICLES or any(m not in (1, 2, 3) for m in self.models):
            raise ConfigError(f"platoon.models must list 3 to {MAX_VEHICLES} models, each 1, 2 or 3; got "
                              f"{list(self.models)}")
        check_positive("platoon.spacing", self.spacing)


@dataclass(frozen=True)
class CAVFaultConfig:
    """The fault of a run.

    ``motor_vehicle``: the vehicle whose motor constant becomes ``motor_loss * C + delta`` (4.1), ``delta``
    band-limited with maximum ``motor_amplitude * C`` (a model-2 vehicle; a list of them: one drawn per run;
    ``"all"``: every model-2 follower). ``fdi_senders``, ``delay_senders``: vehicles whose V2V message to their
    follower may be corrupted (4.2) or delayed (4.3), one drawn per run (``"all"``: every vehicle with a
    follower). ``fdi_amplitude`` in m/s, ``delay`` in s, ``frequency`` (Hz) of the fault signals.
    ``switching``: ``switching_sequence`` classes for ``switching_segment`` s each (Section 7: 50 s).
    ``onset``: when the fault begins (s), one value or a ``[low, high]`` range drawn per run (default 0: from the
    start, as in the paper); before it the run is healthy.

    The fault zoo's classes have a table each (``fault.bias``, ``fault.scaling``, ...; their files in
    ``cav/faults/`` say what each value means), written out only where it differs from its defaults, so that the
    configurations of runs written before read the same. Their message attacks strike where FDI may
    (``fdi_senders``), the torque loss where the motor fault may (``motor_vehicle``).
    """

    name: str = "none"
    frequency: tuple[float, float] = (0.02, 1.0)
    onset: tuple[float, float] | float = field(default=(0.0, 0.0), metadata={"omit_default": True})
    motor_vehicle: int | tuple[int, ...] | str = 2
    motor_loss: float = 0.8
    motor_amplitude: float = 0.5
    fdi_amplitude: float = 3.0
    fdi_senders: tuple[int, ...] | str = (2, 3, 4)
    delay: tuple[float, float] = (1.0, 3.0)
    delay_senders: tuple[int, ...] | str = (2, 3, 4)
    switching_sequence: tuple[str, ...] = ("motor", "fdi", "delay")
    switching_segment: float = 50.0
    bias: BiasSettings = field(default_factory=BiasSettings, metadata={"omit_default": True})
    scaling: ScalingSettings = field(default_factory=ScalingSettings, metadata={"omit_default": True})
    stale: StaleSettings = field(default_factory=StaleSettings, metadata={"omit_default": True})
    random_speed: RandomSpeedSettings = field(default_factory=RandomSpeedSettings, metadata={"omit_default": True})
    stop: StopSettings = field(default_factory=StopSettings, metadata={"omit_default": True})
    replay: ReplaySettings = field(default_factory=ReplaySettings, metadata={"omit_default": True})
    torque: TorqueSettings = field(default_factory=TorqueSettings, metadata={"omit_default": True})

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
        for name in ("motor_vehicle", "fdi_senders", "delay_senders"):
            value = getattr(self, name)
            if isinstance(value, (list, tuple)):
                object.__setattr__(self, name, tuple(value))
                check_choices(f"fault.{name}", tuple(value))
            elif value != "all" and not (name == "motor_vehicle" and type(value) is int):
                raise ConfigError(f"fault.{name} must be a list of vehicles or \"all\", got {value!r}")
        segments = [c for c in fault_names() if c not in ("none", "switching")]
        bad = [c for c in self.switching_sequence if c not in segments]
        if bad or not self.switching_sequence:
            raise ConfigError(f"fault.switching_sequence must list {', '.join(segments)}; got {bad or '[]'}")

    @property
    def motor_vehicles(self) -> tuple[int, ...]:
        """The vehicles a motor fault may strike (one drawn per run where there are several)."""
        return (self.motor_vehicle,) if type(self.motor_vehicle) is int else self.motor_vehicle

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
        n, models = len(self.platoon.models), self.platoon.models
        everywhere = {"motor_vehicle": tuple(k for k in range(2, n + 1) if models[k - 1] == 2),
                      "fdi_senders": tuple(range(1, n)), "delay_senders": tuple(range(1, n))}
        placed = {name: members for name, members in everywhere.items() if getattr(self.fault, name) == "all"}
        for name, members in placed.items():  # "all" stands for every member of this platoon
            if not members:
                raise ConfigError(f"fault.{name} = \"all\": the platoon {list(models)} has no such vehicle")
        if placed:  # a section of its own: the one passed in may serve another platoon
            object.__setattr__(self, "fault", dataclasses.replace(self.fault, **placed))
        fault = self.fault
        for k in fault.motor_vehicles:
            if not 1 <= k <= n or models[k - 1] != 2:
                raise ConfigError(f"fault.motor_vehicle {k} must be a model-2 (electric powertrain) vehicle of the "
                                  f"platoon {list(models)}")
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
        used = fault.switching_sequence if fault.name == "switching" else (fault.name,)
        for name in dict.fromkeys(used):  # the attacks that begin late: their tables have a start
            start = getattr(getattr(fault, name, None), "start", None)
            if start is None:
                continue
            if start[1] + fault.onset[1] >= longest:
                raise ConfigError(f"fault.{name}.start reaches {start[1] + fault.onset[1]} s, not before the end of "
                                  f"the {longest} s it acts for (the run, or a switching segment)")

    def replace(self, **sections: Mapping[str, Any]) -> CAVConfig:
        """A copy with some values changed, e.g. ``cfg.replace(fault={"name": "fdi"})``."""
        return from_mapping(merge(to_mapping(self), sections), CAVConfig)


def platoon_models(vehicles: int) -> tuple[int, ...]:
    """Vehicle models by position for a platoon of ``vehicles``: the paper's five (1, 2, 1, 3, 2), then each
    further vehicle's drawn from the paper's three models by a fixed generator, so that a longer platoon extends a
    shorter one and one size always gives the same platoon."""
    import numpy as np

    if isinstance(vehicles, bool) or not isinstance(vehicles, int) or not 3 <= vehicles <= MAX_VEHICLES:
        raise ConfigError(f"a CAV platoon has 3 to {MAX_VEHICLES} vehicles, got {vehicles!r}")
    drawn = np.random.default_rng(5).integers(1, 4, size=max(vehicles - 5, 0))
    return ((1, 2, 1, 3, 2) + tuple(int(m) for m in drawn))[:vehicles]


def with_members(config: CAVConfig, vehicles: int) -> CAVConfig:
    """``config`` with a platoon of :func:`platoon_models` ``(vehicles)``, every fault class placeable at any
    follower (the motor fault at any model-2 follower) or link, one drawn per run."""
    return config.replace(platoon={"models": list(platoon_models(vehicles))},
                          fault={"motor_vehicle": "all", "fdi_senders": "all", "delay_senders": "all"})
