"""A wheel encoder that loses counts: a dirty code wheel or a failing optical sensor misses a fraction of its
edges, so that wheel's speed reads low. Its speed loop drives the wheel faster until the reading matches the
command, so the robot runs fast on that side and turns, while its encoders, and the speed it sends, say it
goes straight at the commanded speed."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices
from qbot_lab.sim.faults.base import WheelLoss, check_loss, register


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
        check_loss("fault.encoder.loss", self.loss, "an encoder that counts nothing")
        check_choices("fault.encoder.robots", self.robots)


@register
class EncoderFault(WheelLoss):
    """One wheel's encoder counts 1 - ``loss`` of its turn (:meth:`~qbot_lab.sim.testbed.Testbed.scale_encoders`)."""

    name = "encoder"
    Settings = EncoderFaultConfig
    effect = "encoder_gain"
