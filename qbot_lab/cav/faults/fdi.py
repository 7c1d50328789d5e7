"""``fdi`` (paper (4.2)): band-limited noise of maximum ``fault.fdi_amplitude`` (m/s) added to the message one of
``fault.fdi_senders`` (drawn per run) sends its follower."""

from __future__ import annotations

from qbot_lab.cav.faults.base import CAVFault, held_values, link_segment, register, segment_inside
from qbot_lab.signals import band_limited_noise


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
