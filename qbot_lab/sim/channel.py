"""The emulated wireless layer: messages at 10 Hz through a channel with latency, jitter, loss, duplication.

Link ``l`` (1-based) carries qbot ``l``'s measured speed to qbot ``l + 1``. Each message has a sender, a sequence
number (the index of the sample at which it was sent), a send time and a payload speed. The channel decides
each message's arrival time when it is sent (latency, jitter, a fault's extra delay) or that it never arrives
(loss, a fault's drops); a duplicated message arrives a second time later. The lab tier's Wi-Fi adds an
exponential latency tail and a Gilbert-Elliott chain whose bad state loses messages and delays the rest. The
receiver checks for arrivals at every controller tick, keeps the newest message it has and never goes back to
an older one: a message that arrives after a newer one is discarded, and so is every duplicate. Before its first
message a receiver holds 0 m/s (the platoon starts at rest). Since every arrival is drawn when its message is
sent, which message a receiver holds at each time it looks is fixed before the run (:meth:`Channel.listen`);
only the payloads come from the run. With the lab's reference link the computer's messages to qbot1 travel the
same way, as one more link ahead of the V2V ones.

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
        self._buffers(runs, links, samples)

    def _buffers(self, runs: int, links: int, samples: int) -> None:
        # the payloads behind one column of zeros, which a receiver holds before its first message
        self._padded = np.zeros((runs, links, samples + 1))
        self.payload = self._padded[:, :, 1:]
        self._padded_flat = self._padded.reshape(-1)  # a view, which receive() indexes
        self.sent = -1  # index of the last sample whose messages were sent
        self._newest = self._flat = None

    @classmethod
    def joined(cls, channels: list[Channel]) -> Channel:
        """One channel holding the links of ``channels`` side by side (same runs and send times), so that one
        :meth:`receive` serves them all; each keeps the arrivals it drew."""
        joined = cls.__new__(cls)
        for name in ("arrival", "duplicate_arrival", "bad"):
            setattr(joined, name, np.concatenate([getattr(c, name) for c in channels], axis=1))
        joined.send_times = channels[0].send_times
        joined._buffers(*joined.arrival.shape)
        return joined

    def send(self, k: int, payload: np.ndarray) -> None:
        """Each link sends its message of sample ``k`` with ``payload`` (runs, links) in m/s."""
        self.payload[:, :, k] = payload
        self.sent = k

    def listen(self, times: np.ndarray) -> None:
        """Fix the times (s) at which the receivers look for messages; :meth:`receive` reads them by index.

        A receiver holds at time t the newest message that has arrived by then (it never goes back), found per
        link with one search over the earliest arrival of each message or any newer one (a non-decreasing
        sequence). Arrivals are never earlier than sends, so no message is held before it is sent.
        """
        times = np.asarray(times, dtype=float) + _EPS
        runs, links, samples = self.arrival.shape
        earliest = np.minimum.accumulate(self.arrival[..., ::-1], axis=-1)[..., ::-1]
        newest = np.empty((len(times), runs, links), dtype=np.int64)
        for run in range(runs):
            for link in range(links):
                newest[:, run, link] = np.searchsorted(earliest[run, link], times, side="right") - 1
        self._newest = newest
        rows = np.arange(runs * links).reshape(runs, links) * (samples + 1)
        self._flat = rows + newest + 1  # into the padded payloads: column 0 is the 0 m/s held before any message

    def receive(self, at: slice | int) -> tuple[np.ndarray, np.ndarray]:
        """What each receiver holds at the :meth:`listen` times ``at`` (an index or a slice), as (values, seqs).

        Both have shape (times, runs, links) for a slice, (runs, links) for an index; ``seqs`` is -1 before the
        first message. The messages held must have been sent (:meth:`send`).
        """
        if self._newest is None:
            raise RuntimeError("call listen() with the receivers' times before receive()")
        return self._padded_flat[self._flat[at]], self._newest[at]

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
