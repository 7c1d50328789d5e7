"""The healthy platoon: no fault."""

from __future__ import annotations

from qbot_lab.sim.faults.base import Fault, FaultEffects, FaultRealization, register


@register
class NoFault(Fault):
    """The healthy platoon."""

    name = "none"

    def realize(self, rng, config, grid):
        return FaultRealization(params={}, effects=FaultEffects.none(grid))
