"""Random speed (VeReMi extension / F2MD "random speed"): a link's every message carries a speed drawn anew
within the robot's physical range."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices, check_range
from qbot_lab.sim.faults.base import LinkAttack, register


@dataclass(frozen=True)
class RandomSpeedFaultConfig:
    """Random speed on one V2V link.

    Parameters
    ----------
    speed : tuple of float
        Range in m/s each message's speed is drawn from uniformly (default: 0 to the QBot 2e's 0.7 m/s top speed,
        Kobuki specification).
    links : tuple of int
        Links that may carry it, one drawn per run.
    """

    speed: tuple[float, float] = (0.0, 0.7)
    links: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        check_range("fault.random_speed.speed", self.speed)
        check_choices("fault.random_speed.links", self.links)


@register
class RandomSpeedFault(LinkAttack):
    """Every message of one link carries a speed drawn uniformly from ``speed``, whatever the sender's."""

    name = "random_speed"
    Settings = RandomSpeedFaultConfig

    def falsify(self, rng, config, grid, effects, link, start):
        low, high = config.fault.random_speed.speed
        effects.payload_gain[link] = 0.0
        effects.payload_offset[link] = rng.uniform(low, high, len(grid.samples))
        return {"speed": [low, high]}
