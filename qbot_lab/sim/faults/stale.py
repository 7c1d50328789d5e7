"""Stale messages: from its start on, a link's messages repeat the speed its sender had then (a frozen sender
application whose packets still go out with fresh sequence numbers)."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices, check_range
from qbot_lab.sim.faults.base import LinkAttack, first_sample, register


@dataclass(frozen=True)
class StaleFaultConfig:
    """Stale messages on one V2V link.

    Parameters
    ----------
    start : tuple of float
        Range in s of the time the value freezes, drawn uniformly per run (the run's onset).
    links : tuple of int
        Links that may carry it, one drawn per run.
    """

    start: tuple[float, float] = (10.0, 30.0)
    links: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        check_range("fault.stale.start", self.start)
        check_choices("fault.stale.links", self.links)


@register
class StaleFault(LinkAttack):
    """From ``start`` on, every message of one link carries the sender's speed measured at ``start``."""

    name = "stale"
    Settings = StaleFaultConfig

    def falsify(self, rng, config, grid, effects, link, start):
        frozen = first_sample(grid, start)
        effects.payload_source[link, frozen:] = frozen
        return {}
