"""``torque``, a partial loss of motor torque: the motor constant of one of the vehicles a motor fault may strike
(``fault.motor_vehicle``, one drawn per run where there are several) drops to (1 - loss) C in both the torque and
the back-EMF, a gain drop without the motor fault's noise; ``loss`` drawn per run from ``fault.torque.loss``
(default 30-60 %, as the QBot zoo's)."""

from __future__ import annotations

from dataclasses import dataclass

from qbot_lab.cav.faults.base import CAVFault, register, segment_inside
from qbot_lab.config import check_loss


@dataclass(frozen=True)
class TorqueSettings:
    """``loss``: the range of the motor constant's lost fraction, drawn uniformly per run (below 1)."""

    loss: tuple[float, float] = (0.3, 0.6)

    def __post_init__(self) -> None:
        check_loss("fault.torque.loss", self.loss, "a motor with no torque at all")


@register
class TorqueLoss(CAVFault):
    name = "torque"
    draws_frequency = False

    def draw(self, config, rng, frequency, duration, start) -> dict:
        vehicles = config.fault.motor_vehicles
        k = vehicles[0] if len(vehicles) == 1 else int(rng.choice(vehicles))
        return {"name": self.name, "location": f"vehicle{k}", "vehicle": k,
                "loss": float(rng.uniform(*config.fault.torque.loss)), "start": start, "end": start + duration}

    def act(self, segment, t, inputs, r, platoon) -> None:
        inside = segment_inside(segment, t)
        inputs.motor[r, inside] = -segment["loss"] * platoon.vehicles[segment["vehicle"] - 1].motor_constant
        inputs.motor_vehicle[r, inside] = segment["vehicle"]
