"""``delay`` (paper (4.3)), a true delay: the follower of one of ``fault.delay_senders`` (drawn per run) receives
its predecessor's speed ``tau`` s late, ``tau`` drawn per run from ``fault.delay`` (s)."""

from __future__ import annotations

from qbot_lab.cav.faults.base import CAVFault, link_segment, register, segment_inside


@register
class Delay(CAVFault):
    name = "delay"
    holds_messages = True

    def draw(self, config, rng, frequency, duration, start) -> dict:
        f = config.fault  # the frequency is drawn (and unused) as for every fault signal: the runs' bits keep it
        return {**link_segment(self.name, f.delay_senders, rng, duration, start), "delay": float(rng.uniform(*f.delay))}

    def act(self, segment, t, inputs, r, platoon) -> None:
        inside = segment_inside(segment, t)
        inputs.link_vehicle[r, inside] = segment["vehicle"]
        inputs.delay_steps[r, inside] = int(round(segment["delay"] / (t[1] - t[0])))
