"""``none``: the healthy platoon; nothing is drawn and nothing changes."""

from __future__ import annotations

from qbot_lab.cav.faults.base import CAVFault, register


@register
class Healthy(CAVFault):
    name = "none"
    draws_frequency = False

    def draw(self, config, rng, frequency, duration, start) -> dict:
        return {"name": "none"}

    def act(self, segment, t, inputs, r, platoon) -> None:
        return None
