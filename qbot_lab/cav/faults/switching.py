"""``switching`` (paper Section 7): the classes of ``fault.switching_sequence`` one after another, each for
``fault.switching_segment`` s, each drawn as its class draws it."""

from __future__ import annotations

from qbot_lab.cav.faults.base import CAVFault, draw_fault, register


@register
class Switching(CAVFault):
    name = "switching"
    draws_frequency = False

    def segments(self, config, rng) -> list[dict]:
        f = config.fault
        return [draw_fault(config, name, rng, f.switching_segment, i * f.switching_segment)
                for i, name in enumerate(f.switching_sequence)]

    def draw(self, config, rng, frequency, duration, start) -> dict:
        raise NotImplementedError("a switching run is its segments: see segments()")

    def act(self, segment, t, inputs, r, platoon) -> None:
        raise NotImplementedError("a switching run is its segments: each acts as its class does")
