"""``fdi`` (paper (4.2)): band-limited noise of maximum ``fault.fdi_amplitude`` (m/s) added to the message one of
``fault.fdi_senders`` (drawn per run) sends its follower."""

from __future__ import annotations

from qbot_lab.cav.faults.base import CAVFault, segment_inside, held_values, register
from qbot_lab.signals import band_limited_noise


def link_segment(name: str, senders, rng, duration: float, start: float) -> dict:
    """A link fault's segment: the sender drawn from ``senders``, the receiver its follower."""
    sender = int(rng.choice(senders))
    return {"name": name, "location": f"vehicle{sender}->vehicle{sender + 1}", "vehicle": sender + 1,
            "start": start, "end": start + duration}


@register
class FalseData(CAVFault):
    name = "fdi"

    def draw(self, config, rng, frequency, duration, start) -> dict:
        f = config.fault
        return {**link_segment(self.name, f.fdi_senders, rng, duration, start), "frequency": frequency,
                "amplitude": f.fdi_amplitude,
                "values": band_limited_noise(rng, duration=duration, amplitude=f.fdi_amplitude,
                                             period=1 / frequency).values.tolist()}

    def act(self, segment, t, inputs, r, platoon) -> None:
        inside = segment_inside(segment, t)
        inputs.link_vehicle[r, inside] = segment["vehicle"]
        inputs.link_add[r, inside] = held_values(segment, t)[inside]
