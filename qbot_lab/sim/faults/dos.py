"""Denial of service: one V2V link loses its messages in bursts (a fourth class, added to a trained model)."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices, check_range
from qbot_lab.signals import burst_states
from qbot_lab.sim.faults.base import Fault, FaultEffects, FaultRealization, check_links, link_name, register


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
        check_range("fault.dos.burst", self.burst, strict=True)
        check_range("fault.dos.gap", self.gap, strict=True)
        check_choices("fault.dos.links", self.links)


@register
class DosFault(Fault):
    """Denial of service: messages on one V2V link lost in bursts (a Gilbert two-state chain per message).

    The fourth class, added after the paper's three to show a class joining a trained model (paper Section 6).
    """

    name = "dos"
    Settings = DosFaultConfig
    drops_messages = True

    def realize(self, rng, config, grid):
        settings = config.fault.dos
        link = int(rng.choice(settings.links))
        burst, gap = float(rng.uniform(*settings.burst)), float(rng.uniform(*settings.gap))
        period = config.sim.sample_time
        leave_burst, enter_burst = min(1.0, period / burst), min(1.0, period / gap)
        dropped = burst_states(rng.random(len(grid.samples)), enter_burst, leave_burst)
        effects = FaultEffects.none(grid)
        effects.link_drop[link - 1] = dropped
        params = {"location": link_name(link), "link": link, "mean_burst": burst, "mean_gap": gap,
                  "dropped_fraction": float(dropped.mean())}
        return FaultRealization(params=params, effects=effects)

    def check(self, config, span):
        check_links("fault.dos.links", config.fault.dos.links, config)
