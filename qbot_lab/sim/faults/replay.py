"""Data replay (VeReMi extension / F2MD "data replay"): from its start on, a link plays back a stretch of its
sender's earlier messages, over and over."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qbot_lab.config import check_choices, check_replay
from qbot_lab.sim.faults.base import LinkAttack, first_sample, register


@dataclass(frozen=True)
class ReplayFaultConfig:
    """Data replay on one V2V link.

    Parameters
    ----------
    length : tuple of float
        Range in s of the recorded stretch's length, drawn uniformly per run.
    start : tuple of float
        Range in s of the time the playback begins, drawn uniformly per run (the run's onset); the stretch is
        recorded before it, beginning at a time drawn uniformly from those that end by then.
    links : tuple of int
        Links that may carry it, one drawn per run.
    """

    length: tuple[float, float] = (5.0, 10.0)
    start: tuple[float, float] = (15.0, 30.0)
    links: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        check_replay(self.length, self.start)
        check_choices("fault.replay.links", self.links)


@register
class ReplayFault(LinkAttack):
    """From ``start`` on, one link's messages carry the sender's speeds of a recorded stretch, played in a loop."""

    name = "replay"
    Settings = ReplayFaultConfig

    def falsify(self, rng, config, grid, effects, link, start):
        period = config.sim.sample_time
        playback = first_sample(grid, start)
        length = max(1, int(round(float(rng.uniform(*config.fault.replay.length)) / period)))
        recorded = int(rng.integers(0, playback - length + 1))
        later = np.arange(len(grid.samples) - playback)
        effects.payload_source[link, playback:] = recorded + later % length
        return {"recorded": [recorded * period, (recorded + length) * period]}
