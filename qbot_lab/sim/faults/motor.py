"""The motor (internal noise) fault of paper Section 8.1: band-limited noise on one robot's right-wheel command."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices, check_non_negative
from qbot_lab.sim.faults.base import Fault, FaultEffects, FaultRealization, check_robots, noise_at, register


@dataclass(frozen=True)
class MotorFaultConfig:
    """Motor (internal noise) fault: band-limited noise on one robot's right-wheel command.

    Parameters
    ----------
    amplitude : float
        Maximum absolute added wheel command in m/s (paper: 0.05 m/s).
    robots : tuple of int
        Robots (1-based) that may carry it, one drawn uniformly per run (paper: qbot2 or qbot3).
    """

    amplitude: float = 0.05
    robots: tuple[int, ...] = (2, 3)

    def __post_init__(self) -> None:
        check_non_negative("fault.motor.amplitude", self.amplitude)
        check_choices("fault.motor.robots", self.robots)


@register
class MotorFault(Fault):
    """Band-limited noise added to the right wheel's command of one robot (paper 8.1): it turns the robot."""

    name = "motor"
    Settings = MotorFaultConfig

    def realize(self, rng, config, grid):
        settings = config.fault.motor
        robot, frequency, signal = noise_at(rng, config, settings.robots, settings.amplitude)
        effects = FaultEffects.none(grid)
        effects.wheel_offset[:, robot - 1, 1] = signal(grid.ticks)
        params = {"location": f"qbot{robot}", "robot": robot, "wheel": "right", "frequency": frequency,
                  "amplitude": settings.amplitude}
        return FaultRealization(params=params, effects=effects)

    def check(self, config, span):
        check_robots("fault.motor.robots", config.fault.motor.robots, config)
