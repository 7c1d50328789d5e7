"""Partial loss of motor torque on one wheel: its motor constant drops (a weakened magnet or a failing winding),
so the wheel has less torque per ampere and less back-EMF. A gain drop, where the paper's motor fault is noise."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices, check_range
from qbot_lab.errors import ConfigError
from qbot_lab.sim.faults.base import Fault, FaultEffects, FaultRealization, check_robots, register


@dataclass(frozen=True)
class TorqueFaultConfig:
    """Partial loss of motor torque on one wheel of one robot.

    Parameters
    ----------
    loss : tuple of float
        Range of the fraction of the motor constant lost, drawn uniformly per run (0: none, below 1).
    robots : tuple of int
        Robots (1-based) that may carry it, one drawn per run; the wheel (left or right) is drawn too.
    """

    loss: tuple[float, float] = (0.3, 0.6)
    robots: tuple[int, ...] = (2, 3)

    def __post_init__(self) -> None:
        check_range("fault.torque.loss", self.loss)
        if self.loss[1] >= 1.0:
            raise ConfigError(f"fault.torque.loss must stay below 1 (a wheel with no torque at all), got "
                              f"{list(self.loss)}")
        check_choices("fault.torque.robots", self.robots)


@register
class TorqueFault(Fault):
    """One wheel's motor constant times 1 - ``loss``: that wheel lags its command until its loop makes up for it."""

    name = "torque"
    Settings = TorqueFaultConfig
    table_at_defaults = False

    def realize(self, rng, config, grid):
        settings = config.fault.torque
        robot = int(rng.choice(settings.robots))
        wheel = int(rng.integers(2))
        loss = float(rng.uniform(*settings.loss))
        effects = FaultEffects.none(grid)
        effects.motor_gain[robot - 1, wheel] = 1.0 - loss
        params = {"location": f"qbot{robot}", "robot": robot, "wheel": ("left", "right")[wheel], "loss": loss}
        return FaultRealization(params=params, effects=effects)

    def check(self, config, span):
        check_robots("fault.torque.robots", config.fault.torque.robots, config)
