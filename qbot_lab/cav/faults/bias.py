"""``bias``, constant speed offset (VeReMi extension / F2MD "constant speed offset"): every message of one link
carries the sender's speed plus a constant offset, its size drawn from ``fault.bias.offset`` (m/s), its sign too.
The default, 2-5 m/s, is 0.7-1.7 times FDI's 3 m/s maximum, as the QBot zoo's 3-8 cm/s is of its 5 cm/s."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.cav.faults.base import LinkAttack, register
from qbot_lab.config import check_range


@dataclass(frozen=True)
class BiasSettings:
    """``offset``: the range (m/s) the offset's size is drawn from, uniformly per run."""

    offset: tuple[float, float] = (2.0, 5.0)

    def __post_init__(self) -> None:
        check_range("fault.bias.offset", self.offset)


@register
class Bias(LinkAttack):
    name = "bias"

    def values(self, settings, config, rng, begins, start) -> dict:
        return {"offset": float(rng.uniform(*settings.offset)) * float(rng.choice((-1.0, 1.0)))}

    def falsify(self, segment, t, inside, inputs, r) -> None:
        inputs.link_add[r, inside] = segment["offset"]
