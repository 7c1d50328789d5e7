"""A wheel encoder that loses counts: a dirty code wheel or a failing optical sensor misses a fraction of its
edges, so that wheel's speed reads low. Its speed loop drives the wheel faster until the reading matches the
command, so the robot runs fast on that side and turns, while its encoders, and the speed it sends, say it
goes straight at the commanded speed."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices, check_range
from qbot_lab.errors import ConfigError
from qbot_lab.sim.faults.base import Fault, FaultEffects, FaultRealization, check_robots, register


@dataclass(frozen=True)
class EncoderFaultConfig:
    """Lost encoder counts on one wheel of one robot.

    Parameters
    ----------
    loss : tuple of float
        Range of the fraction of the encoder's counts lost, drawn uniformly per run (0: none, below 1).
    robots : tuple of int
        Robots (1-based) that may carry it, one drawn per run; the wheel (left or right) is drawn too.
    """

    loss: tuple[float, float] = (0.05, 0.2)
    robots: tuple[int, ...] = (2, 3)

    def __post_init__(self) -> None:
        check_range("fault.encoder.loss", self.loss)
        if self.loss[1] >= 1.0:
            raise ConfigError(f"fault.encoder.loss must stay below 1 (an encoder that counts nothing), got "
                              f"{list(self.loss)}")
        check_choices("fault.encoder.robots", self.robots)


@register
class EncoderFault(Fault):
    """One wheel's encoder counts 1 - ``loss`` of its turn (:meth:`~qbot_lab.sim.testbed.Testbed.scale_encoders`)."""

    name = "encoder"
    Settings = EncoderFaultConfig
    table_at_defaults = False

    def realize(self, rng, config, grid):
        settings = config.fault.encoder
        robot = int(rng.choice(settings.robots))
        wheel = int(rng.integers(2))
        loss = float(rng.uniform(*settings.loss))
        effects = FaultEffects.none(grid)
        effects.encoder_gain[robot - 1, wheel] = 1.0 - loss
        params = {"location": f"qbot{robot}", "robot": robot, "wheel": ("left", "right")[wheel], "loss": loss}
        return FaultRealization(params=params, effects=effects)

    def check(self, config, span):
        check_robots("fault.encoder.robots", config.fault.encoder.robots, config)
