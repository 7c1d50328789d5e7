"""Eventual stop (VeReMi extension / F2MD "eventual stop"): from its start on, a link's messages say the sender
stands still."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices, check_range
from qbot_lab.sim.faults.base import LinkAttack, first_sample, register


@dataclass(frozen=True)
class StopFaultConfig:
    """Eventual stop on one V2V link.

    Parameters
    ----------
    start : tuple of float
        Range in s of the time the reported speed drops to 0, drawn uniformly per run (the run's onset).
    links : tuple of int
        Links that may carry it, one drawn per run.
    """

    start: tuple[float, float] = (10.0, 30.0)
    links: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        check_range("fault.stop.start", self.start)
        check_choices("fault.stop.links", self.links)


@register
class StopFault(LinkAttack):
    """From ``start`` on, every message of one link carries 0 m/s."""

    name = "stop"
    Settings = StopFaultConfig

    def falsify(self, rng, config, grid, effects, link, start):
        effects.payload_gain[link, first_sample(grid, start):] = 0.0
        return {}
