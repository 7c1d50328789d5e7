"""A run whose fault class changes every segment (paper Sections 7 and 8.4, Figs. 5 and 10)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qbot_lab.config import check_positive
from qbot_lab.errors import ConfigError
from qbot_lab.sim.faults.base import Fault, FaultEffects, FaultRealization, fault_names, get_fault, register


@dataclass(frozen=True)
class SwitchingFaultConfig:
    """A run whose fault changes class every ``segment`` s, in ``sequence`` order (paper Figs. 5 and 10).

    Each segment's fault is drawn as a run of that class would draw it.
    """

    sequence: tuple[str, ...] = ("motor", "fdi", "delay")
    segment: float = 90.0

    def __post_init__(self) -> None:
        if not self.sequence or any(name not in fault_names() or name == "switching" for name in self.sequence):
            raise ConfigError(f"fault.switching.sequence must name fault classes, got {list(self.sequence)!r}")
        check_positive("fault.switching.segment", self.segment)


@register
class SwitchingFault(Fault):
    """The fault class changes every segment (paper Sections 7 and 8.4: 90 s each of motor, FDI, delay)."""

    name = "switching"
    Settings = SwitchingFaultConfig

    def realize(self, rng, config, grid):
        settings = config.fault.switching
        effects = FaultEffects.none(grid)
        segments = []
        for index, label in enumerate(_cycle(settings.sequence, config.sim.duration, settings.segment)):
            start, end = index * settings.segment, min((index + 1) * settings.segment, config.sim.duration)
            part = get_fault(label).realize(rng.spawn(1)[0], config, grid)
            ticks = (grid.ticks >= start) & (grid.ticks < end)
            sent = (grid.samples >= start) & (grid.samples < end)
            effects.splice(part.effects, ticks, sent)
            segments.append({"start": start, "end": end, "name": label, **part.params})
        return FaultRealization(params={"segments": segments}, effects=effects)

    def check(self, config, span):
        # every class of the sequence must fit into one segment
        for label in dict.fromkeys(config.fault.switching.sequence):
            get_fault(label).check(config, config.fault.switching.segment)


def _cycle(sequence, duration: float, segment: float) -> list[str]:
    count = int(np.ceil(duration / segment - 1e-9))
    return [sequence[i % len(sequence)] for i in range(count)]
