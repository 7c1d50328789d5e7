"""Partial loss of motor torque on one wheel: its motor constant drops (a weakened magnet or a failing winding),
so the wheel has less torque per ampere and less back-EMF. A gain drop, where the paper's motor fault is noise."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.config import check_choices
from qbot_lab.sim.faults.base import WheelLoss, check_loss, register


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
        check_loss("fault.torque.loss", self.loss, "a wheel with no torque at all")
        check_choices("fault.torque.robots", self.robots)


@register
class TorqueFault(WheelLoss):
    """One wheel's motor constant times 1 - ``loss``: that wheel lags its command until its loop makes up for it."""

    name = "torque"
    Settings = TorqueFaultConfig
    effect = "motor_gain"
