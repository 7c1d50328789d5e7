"""Communication delay on one V2V link (paper Section 8.3, (4.3)): constant or varying in time."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from qbot_lab.config import check_choices, check_range
from qbot_lab.errors import ConfigError
from qbot_lab.sim.faults.base import (
    Fault,
    FaultEffects,
    FaultRealization,
    check_links,
    draw_frequency,
    link_name,
    noise,
    register,
)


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
        check_range("fault.delay.delay", self.delay)
        if self.mode not in ("constant", "varying"):
            raise ConfigError(f"fault.delay.mode must be 'constant' or 'varying', got {self.mode!r}")
        check_choices("fault.delay.links", self.links)


@register
class DelayFault(Fault):
    """Messages on one V2V link held back (paper 8.3, (4.3)): a constant delay, or one that varies in time."""

    name = "delay"
    Settings = DelayFaultConfig
    holds_messages = True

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
            frequency = draw_frequency(rng, config)
            wander = noise(rng, config, frequency, 1.0)(grid.samples)
            effects.link_delay[link - 1] = low + (high - low) * 0.5 * (1.0 + wander)
            params.update(delay_range=[low, high], frequency=frequency)
        return FaultRealization(params=params, effects=effects)

    def check(self, config, span):
        check_links("fault.delay.links", config.fault.delay.links, config)
        if config.fault.delay.delay[1] >= span:
            raise ConfigError(f"fault.delay.delay reaches {config.fault.delay.delay[1]} s, not shorter than the "
                              f"{span} s it acts for (the run, or a switching segment)")
