"""``replay``, data replay (VeReMi extension / F2MD "data replay"): from its start on, one link plays back a stretch
of its sender's earlier speeds, over and over, under fresh sequence numbers. The stretch's length is drawn from
``fault.replay.length`` (s), the playback's start from ``fault.replay.start`` (s after the segment's start: the
run's onset), and the stretch's beginning uniformly from the times that end it by then."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qbot_lab.cav.faults.base import LinkAttack, register
from qbot_lab.config import check_replay


@dataclass(frozen=True)
class ReplaySettings:
    """``length``: the range (s) of the recorded stretch's length; ``start``: the range (s) of the playback's
    start; both drawn uniformly per run."""

    length: tuple[float, float] = (5.0, 10.0)
    start: tuple[float, float] = (15.0, 30.0)

    def __post_init__(self) -> None:
        check_replay(self.length, self.start)


@register
class Replay(LinkAttack):
    name = "replay"

    def values(self, settings, config, rng, begins, start) -> dict:
        period = config.sim.sample_time  # the stretch is whole recorded samples, as the playback's start
        length = max(1, int(round(float(rng.uniform(*settings.length)) / period)))
        recorded = int(rng.integers(int(np.ceil(begins / period - 1e-9)), int(round(start / period)) - length + 1))
        return {"recorded": [round(recorded * period, 9), round((recorded + length) * period, 9)]}

    def falsify(self, segment, t, inside, inputs, r) -> None:
        h = t[1] - t[0]
        steps = np.flatnonzero(inside)
        recorded, end = (int(round(x / h)) for x in segment["recorded"])
        length = max(1, end - recorded)
        inputs.delay_steps[r, steps] = steps - (recorded + (steps - steps[0]) % length)
        inputs.forged[r, steps] = True
