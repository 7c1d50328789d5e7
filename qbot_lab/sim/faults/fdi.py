"""False data injection (paper Section 8.2, (4.2)): band-limited noise added to the speed one V2V link carries."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices, check_non_negative
from qbot_lab.sim.faults.base import Fault, FaultEffects, FaultRealization, check_links, link_name, noise_at, register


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
        check_non_negative("fault.fdi.amplitude", self.amplitude)
        check_choices("fault.fdi.links", self.links)


@register
class FdiFault(Fault):
    """False data injection: band-limited noise added to the payload of one V2V link (paper 8.2, (4.2))."""

    name = "fdi"
    Settings = FdiFaultConfig

    def realize(self, rng, config, grid):
        settings = config.fault.fdi
        link, frequency, signal = noise_at(rng, config, settings.links, settings.amplitude)
        effects = FaultEffects.none(grid)
        effects.payload_offset[link - 1] = signal(grid.samples)
        params = {"location": link_name(link), "link": link, "frequency": frequency,
                  "amplitude": settings.amplitude}
        return FaultRealization(params=params, effects=effects)

    def check(self, config, span):
        check_links("fault.fdi.links", config.fault.fdi.links, config)
