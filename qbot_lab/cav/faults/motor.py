"""``motor`` (paper (4.1)): vehicle ``fault.motor_vehicle``'s motor constant becomes ``motor_loss * C + delta(t)``
in both the torque and the back-EMF, ``delta`` band-limited noise of maximum ``motor_amplitude * C``; where
several vehicles are listed, one is drawn per run (one alone draws nothing, so its runs keep their bits)."""

from __future__ import annotations

from qbot_lab.cav.faults.base import CAVFault, segment_inside, held_values, register
from qbot_lab.signals import band_limited_noise


@register
class Motor(CAVFault):
    name = "motor"

    def draw(self, config, rng, frequency, duration, start) -> dict:
        f = config.fault
        vehicles = f.motor_vehicles
        k = vehicles[0] if len(vehicles) == 1 else int(rng.choice(vehicles))
        return {"name": self.name, "location": f"vehicle{k}", "vehicle": k, "frequency": frequency,
                "amplitude": f.motor_amplitude, "loss": f.motor_loss, "start": start, "end": start + duration,
                "values": band_limited_noise(rng, duration=duration, amplitude=f.motor_amplitude,
                                             period=1 / frequency).values.tolist()}

    def act(self, segment, t, inputs, r, platoon) -> None:
        inside = segment_inside(segment, t)
        car = platoon.vehicles[segment["vehicle"] - 1]
        inputs.motor[r, inside] = (segment["loss"] - 1.0) * car.motor_constant + \
            held_values(segment, t)[inside] * car.motor_constant
        inputs.motor_vehicle[r, inside] = segment["vehicle"]
