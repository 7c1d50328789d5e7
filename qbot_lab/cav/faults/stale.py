"""``stale`` messages: from its start on, every message of one link repeats the speed its sender had then (a frozen
sender application whose packets still go out with fresh sequence numbers); the start is drawn from
``fault.stale.start`` (s after the segment's start: the run's onset)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qbot_lab.cav.faults.base import LinkAttack, register
from qbot_lab.config import check_range


@dataclass(frozen=True)
class StaleSettings:
    """``start``: the range (s) of the time the value freezes, drawn uniformly per run."""

    start: tuple[float, float] = (10.0, 30.0)

    def __post_init__(self) -> None:
        check_range("fault.stale.start", self.start)


@register
class Stale(LinkAttack):
    name = "stale"

    def falsify(self, segment, t, inside, inputs, r) -> None:
        steps = np.flatnonzero(inside)
        inputs.delay_steps[r, steps] = steps - steps[0]  # each message reads the speed of the start's step
        inputs.forged[r, steps] = True
