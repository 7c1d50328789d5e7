"""``stop``, eventual stop (VeReMi extension / F2MD "eventual stop"): from its start on, every message of one link
says the sender stands still (0 m/s: the platoon's operating point); the start is drawn from ``fault.stop.start``
(s after the segment's start: the run's onset)."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.cav.faults.base import LinkAttack, register
from qbot_lab.config import check_range


@dataclass(frozen=True)
class StopSettings:
    """``start``: the range (s) of the time the reported speed drops to 0, drawn uniformly per run."""

    start: tuple[float, float] = (10.0, 30.0)

    def __post_init__(self) -> None:
        check_range("fault.stop.start", self.start)


@register
class Stop(LinkAttack):
    name = "stop"

    def falsify(self, segment, t, inside, inputs, r) -> None:
        inputs.link_gain[r, inside] = 0.0
