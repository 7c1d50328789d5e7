"""``scaling``: every message of one link carries the sender's speed times a factor drawn per run from
``fault.scaling.factor`` (a miscalibrated or tampered sender; default 0.5-0.8, as the QBot zoo's)."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.cav.faults.base import LinkAttack, register
from qbot_lab.config import check_range


@dataclass(frozen=True)
class ScalingSettings:
    """``factor``: the range the factor is drawn from, uniformly per run."""

    factor: tuple[float, float] = (0.5, 0.8)

    def __post_init__(self) -> None:
        check_range("fault.scaling.factor", self.factor)


@register
class Scaling(LinkAttack):
    name = "scaling"

    def values(self, settings, config, rng, begins, start) -> dict:
        return {"factor": float(rng.uniform(*settings.factor))}

    def falsify(self, segment, t, inside, inputs, r) -> None:
        inputs.link_gain[r, inside] = segment["factor"]
