"""Constant speed offset (VeReMi extension / F2MD "constant speed offset"): a link's messages carry the sender's
speed plus a constant bias."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices, check_range
from qbot_lab.sim.faults.base import LinkAttack, register


@dataclass(frozen=True)
class BiasFaultConfig:
    """Constant speed offset on one V2V link.

    Parameters
    ----------
    offset : tuple of float
        Range in m/s of the bias' size, drawn uniformly per run; its sign is drawn too.
    links : tuple of int
        Links that may carry it, one drawn per run.
    """

    offset: tuple[float, float] = (0.03, 0.08)
    links: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        check_range("fault.bias.offset", self.offset)
        check_choices("fault.bias.links", self.links)


@register
class BiasFault(LinkAttack):
    """Every message of one link carries the sender's measured speed plus a constant offset (m/s)."""

    name = "bias"
    Settings = BiasFaultConfig

    def falsify(self, rng, config, grid, effects, link, start):
        low, high = config.fault.bias.offset
        offset = float(rng.uniform(low, high)) * float(rng.choice((-1.0, 1.0)))
        effects.payload_offset[link] = offset
        return {"offset": offset}
