"""``random_speed`` (VeReMi extension / F2MD "random speed"): every message of one link carries a speed drawn anew,
one per ``sim.sample_time``, uniformly from ``fault.random_speed.speed`` (m/s), whatever the sender's. The default
is the span of the platoon's speeds (the leader's reference reaches +-30 m/s about its operating point)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qbot_lab.cav.faults.base import LinkAttack, register
from qbot_lab.config import check_range


@dataclass(frozen=True)
class RandomSpeedSettings:
    """``speed``: the range (m/s) each message's speed is drawn from."""

    speed: tuple[float, float] = (-30.0, 30.0)

    def __post_init__(self) -> None:
        check_range("fault.random_speed.speed", self.speed, low=-float("inf"))


@register
class RandomSpeed(LinkAttack):
    name = "random_speed"

    def values(self, settings, config, rng, begins, start) -> dict:
        count = int(np.ceil((config.sim.duration - begins) / config.sim.sample_time)) + 1
        return {"speed": list(settings.speed), "period": config.sim.sample_time,
                "values": rng.uniform(*settings.speed, count).tolist()}

    def falsify(self, segment, t, inside, inputs, r) -> None:
        message = np.floor((t[inside] - segment["start"]) / segment["period"] + 1e-9).astype(int)
        inputs.link_gain[r, inside] = 0.0
        inputs.link_add[r, inside] = np.asarray(segment["values"])[np.minimum(message, len(segment["values"]) - 1)]
