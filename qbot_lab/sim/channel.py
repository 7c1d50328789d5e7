"""The emulated wireless layer: messages at 10 Hz through a channel with latency, jitter, loss, duplication.

Link ``l`` (1-based) carries qbot ``l``'s measured speed to qbot ``l + 1``. Each message has a sender, a sequence
number (the index of the sample at which it was sent), a send time and a payload speed. The channel decides
each message's arrival time when it is sent (latency, jitter, a fault's extra delay) or that it never arrives
(loss, a fault's drops); a duplicated message arrives a second time later. The lab tier's Wi-Fi adds an
exponential latency tail and a Gilbert-Elliott chain whose bad state loses messages and delays the rest. The
receiver checks for arrivals at every controller tick, keeps the newest message it has and never goes back to
an older one: a message that arrives after a newer one is discarded, and so is every duplicate. Before its first
message a receiver holds 0 m/s (the platoon starts at rest). With the lab's reference link the computer's
messages to qbot1 travel the same way, as one more link ahead of the V2V ones.

Everything is vectorised over runs and links: arrays have shape (runs, links, samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qbot_lab.signals import burst_states
from qbot_lab.sim.config import ChannelConfig

__all__ = ["Message", "Channel"]

_EPS = 1e-9  # s: a message arriving at t is usable at t


@dataclass(frozen=True)
class Message:
    """One V2V message: ``sender`` (robot number), ``seq``, ``send_time`` (s), ``payload`` (speed, m/s)."""

    sender: int
    seq: int
    send_time: float
    payload: float


class Channel:
    """All V2V links of ``runs`` runs.

    Parameters
    ----------
    config : ChannelConfig
        Latency, jitter, loss and duplication.
    rngs : list of numpy.random.Generator
        One ``channel`` stream per run; the same number of draws is taken whatever the settings.
    send_times : ndarray, shape (K,)
        Times of the messages, one per link per sample, in s.
    link_delay : ndarray, shape (runs, links, K)
        Extra delay of each message in s (the delay fault).
    link_drop : ndarray of bool, shape (runs, links, K)
        Messages that are lost regardless of the channel (a packet-loss fault).
    wifi_rngs : list of numpy.random.Generator, optional
        One ``wifi`` stream per run, for the latency tail and the bursts (needed when either is on).
    """

    def __init__(self, config: ChannelConfig, rngs: list[np.random.Generator], send_times: np.ndarray,
                 link_delay: np.ndarray, link_drop: np.ndarray, wifi_rngs: list[np.random.Generator] | None = None):
        runs, links, samples = link_delay.shape
        draws = np.stack([rng.random((4, links, samples)) for rng in rngs], axis=1)  # (4, runs, links, K)
        jitter, lost, duplicated, second = draws
        period = float(send_times[1] - send_times[0]) if samples > 1 else 0.0
        self.send_times = send_times
        arrival = send_times + config.latency + config.jitter * jitter + link_delay
        lost = lost < config.loss
        self.bad = np.zeros((runs, links, samples), dtype=bool)
        if config.jitter_tail or config.burst_enter:
            if wifi_rngs is None:
                raise ValueError("a channel with a latency tail or bursts needs wifi_rngs")
            wifi = np.stack([rng.random((3, links, samples)) for rng in wifi_rngs], axis=1)  # (3, runs, links, K)
            tail, chain, burst_lost = wifi
            self.bad = burst_states(chain, config.burst_enter, config.burst_leave)
            arrival = arrival - config.jitter_tail * np.log1p(-tail) + config.burst_latency * self.bad
            lost = lost | (self.bad & (burst_lost < config.burst_loss))
        self.arrival = np.where(lost | link_drop, np.inf, arrival)
        self.duplicate_arrival = np.where(duplicated < config.duplication, self.arrival + period * second, np.inf)
        self.payload = np.zeros((runs, links, samples))
        self.sent = -1  # index of the last sample whose messages were sent
        self.held_seq = np.full((runs, links), -1)
        self.held = np.zeros((runs, links))
        delays = self.arrival - send_times
        longest = float(delays[np.isfinite(delays)].max(initial=0.0))
        # messages older than this many samples can no longer arrive for the first time
        self._window = int(np.ceil(longest / period)) + 1 if period > 0 else samples

    @classmethod
    def joined(cls, channels: list[Channel]) -> Channel:
        """One channel holding the links of ``channels`` side by side (same runs and send times), so that one
        :meth:`receive` serves them all; each keeps the arrivals it drew."""
        joined = cls.__new__(cls)
        for name in ("arrival", "duplicate_arrival", "payload", "bad", "held_seq", "held"):
            setattr(joined, name, np.concatenate([getattr(c, name) for c in channels], axis=1))
        joined.send_times, joined.sent = channels[0].send_times, -1
        joined._window = max(c._window for c in channels)
        return joined

    def send(self, k: int, payload: np.ndarray) -> None:
        """Each link sends its message of sample ``k`` with ``payload`` (runs, links) in m/s."""
        self.payload[:, :, k] = payload
        self.sent = k

    def receive(self, k: int, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What each receiver holds at ``times`` (between sample ``k`` and the next), as (values, seqs).

        Both have shape (len(times), runs, links); ``seqs`` is -1 before the first message.
        """
        first = max(0, k - self._window)
        arrival = self.arrival[:, :, first : k + 1]  # only messages sent so far can have arrived
        seq = np.arange(first, k + 1)
        arrived = arrival[None] <= np.asarray(times)[:, None, None, None] + _EPS
        newest = np.where(arrived, seq, -1).max(axis=-1)  # (times, runs, links)
        newest = np.maximum.accumulate(np.maximum(newest, self.held_seq[None]), axis=0)
        values = np.where(newest >= 0, np.take_along_axis(self.payload[None], np.maximum(newest, 0)[..., None],
                                                          axis=-1)[..., 0], self.held[None])
        self.held_seq, self.held = newest[-1], values[-1]
        return values, newest

    def messages(self, run: int, link: int) -> list[Message]:
        """The messages link ``link`` (1-based) of run ``run`` has sent so far."""
        return [Message(sender=link, seq=k, send_time=float(self.send_times[k]),
                        payload=float(self.payload[run, link - 1, k])) for k in range(self.sent + 1)]

    def statistics(self, run: int) -> list[dict[str, float]]:
        """Per link: messages sent, lost, duplicated, discarded for arriving after a newer one, sent in the
        bad state, and the delivered messages' latency (mean and 99th percentile, s)."""
        stats = []
        for link in range(self.arrival.shape[1]):
            arrival = self.arrival[run, link]
            later_min = np.minimum.accumulate(arrival[::-1])[::-1]  # earliest arrival of this or any newer one
            overtaken = np.isfinite(arrival[:-1]) & (later_min[1:] < arrival[:-1] - _EPS)
            delays = (arrival - self.send_times)[np.isfinite(arrival)]
            stats.append({
                "sent": int(arrival.size),
                "lost": int(np.sum(~np.isfinite(arrival))),
                "duplicated": int(np.sum(np.isfinite(self.duplicate_arrival[run, link]))),
                "discarded_late": int(overtaken.sum()),
                "sent_in_burst": int(self.bad[run, link].sum()),
                "latency_mean_s": float(np.mean(delays)) if delays.size else None,
                "latency_p99_s": float(np.percentile(delays, 99)) if delays.size else None,
            })
        return stats
