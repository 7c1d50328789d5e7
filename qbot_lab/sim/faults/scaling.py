"""Speed scaling: a link's messages carry the sender's speed times a factor (a miscalibrated or tampered sender)."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices, check_range
from qbot_lab.sim.faults.base import LinkAttack, register


@dataclass(frozen=True)
class ScalingFaultConfig:
    """Speed scaling on one V2V link.

    Parameters
    ----------
    factor : tuple of float
        Range of the factor, drawn uniformly per run (default: the sender's speed reported at 50-80 %).
    links : tuple of int
        Links that may carry it, one drawn per run.
    """

    factor: tuple[float, float] = (0.5, 0.8)
    links: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        check_range("fault.scaling.factor", self.factor)
        check_choices("fault.scaling.links", self.links)


@register
class ScalingFault(LinkAttack):
    """Every message of one link carries the sender's measured speed times a constant factor."""

    name = "scaling"
    Settings = ScalingFaultConfig

    def falsify(self, rng, config, grid, effects, link, start):
        factor = float(rng.uniform(*config.fault.scaling.factor))
        effects.payload_gain[link] = factor
        return {"factor": factor}
