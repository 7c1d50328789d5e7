"""The predecessor's speed as a follower holds it: what explains bursty message loss (the dos class).

A follower drives on the newest V2V message it holds; while a burst drops messages, it holds the last one. Its
recorded sequence numbers (``Run.msg_seq``: the held message's sample index) show the hold: the held message's
age grows by one sample per sample. A link's usual age (its latency, or a constant delay) is not a hold: the
least age seen so far is taken off, so a delayed link reads as the predecessor's speed itself, and only what a
burst adds stays:

    a(k) = k - s(k),   m(k) = min_{j <= k} a(j),   h(k) = x(s(k_c) + m(k_c))

where ``s`` is the held sequence number, ``x`` the predecessor's measured speed and ``k_c`` the last sample at
which ``s`` changed (the value is read when a message arrives, then held; at most ``HOLD_REACH`` samples back).
Before the first message, h(k) = x(k). Causal: h(k) reads nothing after k, so a novice's network can take it as
an input, fed online by :class:`HoldReader`; :func:`held_speed` is the same for a whole run.

Where a link shows no hold, the held speed is the speed itself and an operator on it is the healthy operator: it
matches any fault that leaves the messages alone as well as that fault's own operator does. So a hypothesis of
lost messages is open only where the receiver's record shows a hold: e(k) = a(k) - m(k), the excess age, reached
its ``gate`` (samples; learnt from the training runs, :func:`hold_gate`) within the residual window
(:func:`longest_hold`).

The record also shows a link that delivers late: a delayed link's freshest message over a window is older than
every other link's (:func:`late_links`, :class:`LateWatch`), whatever the delay's length, where the delay-aware
operators' lag search covers only the lags their training showed. A fault that leaves the messages' timing alone
cannot hold at such a link's receiver (:attr:`~qbot_lab.diagnosis.expert.classifier.Hypothesis.on_time`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["HOLD_REACH", "NO_MESSAGE", "held_speed", "excess_age", "longest_hold", "hold_gate", "hold_open",
           "late_links", "HoldReader", "LateWatch"]

#: The age (samples) a link counts with before its first message: older than any message's.
NO_MESSAGE = 2**30

#: Samples back a newly arrived message's value is read from (a message this stale beyond the link's usual age
#: is read at this reach instead).
HOLD_REACH = 64


def excess_age(seq: np.ndarray) -> np.ndarray:
    """e(k) = a(k) - m(k) in samples over a run (0 before the first message), shape of ``seq``."""
    seq = np.asarray(seq).astype(np.int64)
    k = np.arange(len(seq))
    valid = seq >= 0
    age = np.where(valid, k - seq, len(seq))
    return np.where(valid, age - np.minimum.accumulate(age), 0)


def held_speed(speed: np.ndarray, seq: np.ndarray, reach: int = HOLD_REACH) -> np.ndarray:
    """h(k) of the module docstring for one link over a run: ``speed`` (N,) the sender's measured speed in m/s,
    ``seq`` (N,) the receiver's held sequence numbers (-1 before the first message)."""
    seq = np.asarray(seq).astype(np.int64)
    k = np.arange(len(seq))
    valid = seq >= 0
    changed = valid & (seq != np.concatenate([[-1], seq[:-1]]))
    source = k - np.minimum(excess_age(seq), reach - 1)  # s(k) + m(k) = k - e(k), at most reach - 1 back
    anchor = np.maximum.accumulate(np.where(changed, k, 0))
    return np.asarray(speed)[np.where(valid, source[anchor], k)]


def longest_hold(seq: np.ndarray, window: int) -> np.ndarray:
    """The largest excess age over samples k - ``window`` .. k, for every k (samples)."""
    excess = np.concatenate([np.zeros(window, dtype=np.int64), excess_age(seq)])
    return np.lib.stride_tricks.sliding_window_view(excess, window + 1).max(axis=1)


def hold_gate(own: Sequence[np.ndarray], others: Sequence[np.ndarray], target: int) -> int:
    """The gate of a hypothesis of lost messages at follower ``target``, from the ``Run.msg_seq`` arrays of its
    own training runs and of the other classes': halfway between the longest excess age on that link in
    ``others`` and the shortest run's longest in ``own`` (the widest margin between them, so holds a little
    longer than the training channel's, such as a real link's occasional loss, stay closed), and at least one
    sample above ``others``'."""
    def longest(seq):
        return int(excess_age(seq[target - 2]).max())

    theirs = max((longest(seq) for seq in others), default=0)
    ours = min((longest(seq) for seq in own), default=theirs + 1)
    return max(theirs + 1, -(-(theirs + ours) // 2))


def hold_open(msg_seq: np.ndarray, target: int, gate: int, window: int) -> np.ndarray:
    """Per sample of a run (its ``Run.msg_seq``), whether follower ``target``'s link showed a hold of ``gate``
    samples or more within the last ``window`` + 1 samples, shape (N,)."""
    return longest_hold(msg_seq[target - 2], window) >= gate


def _later_than_others(freshest: np.ndarray) -> np.ndarray:
    """Per link (axis 0), whether its freshest age exceeds every other link's by a sample or more; never with
    one link (no other to compare with)."""
    if freshest.shape[0] < 2:
        return np.zeros(freshest.shape, dtype=bool)
    ranked = np.sort(freshest, axis=0)
    others = np.where(freshest == ranked[-1], ranked[-2], ranked[-1])  # the oldest of the other links
    return freshest - others >= 1


def late_links(msg_seq: np.ndarray, window: int) -> np.ndarray:
    """Per link and sample of a run (its ``Run.msg_seq``, (links, N)), whether the link was late over samples
    k - ``window`` .. k: the freshest message it delivered there was older than every other link's freshest,
    by a sample or more; never before a full window (the links' first messages arrive unevenly). Bursts of loss
    age a link's messages for a few samples, not for a whole window; a platoon's usual latency ages every link
    alike."""
    seq = np.asarray(msg_seq).astype(np.int64)
    age = np.where(seq >= 0, np.arange(seq.shape[1]) - seq, NO_MESSAGE)
    padded = np.concatenate([np.full((seq.shape[0], window), NO_MESSAGE), age], axis=1)
    freshest = np.lib.stride_tricks.sliding_window_view(padded, window + 1, axis=1).min(axis=2)
    late = _later_than_others(freshest)
    late[:, :window] = False
    return late


class LateWatch:
    """:func:`late_links` one sample at a time, for links x runs: a ring of the last ``window`` + 1 ages."""

    def __init__(self, links: int, runs: int, window: int):
        self._ages = np.zeros((window + 1, links, runs))
        self.reset()

    def reset(self) -> None:
        """Forget every message: no link has delivered one yet."""
        self._ages[...] = NO_MESSAGE
        self._k = 0

    def step(self, seq: np.ndarray) -> np.ndarray:
        """Take sample k's held sequence numbers (links, runs); returns whether each link is late, (links, runs)."""
        k = self._k
        self._ages[k % len(self._ages)] = np.where(seq >= 0, k - seq, NO_MESSAGE)
        self._k += 1
        return _later_than_others(self._ages.min(axis=0)) & (k + 1 >= len(self._ages))


class HoldReader:
    """:func:`held_speed` one sample at a time, for arrays of links (any shape), with no allocation but the
    arithmetic's temporaries."""

    def __init__(self, shape: tuple[int, ...], reach: int = HOLD_REACH):
        self.shape, self.reach = tuple(shape), reach
        self._ring = np.zeros((reach, *self.shape))
        self._best = np.zeros(self.shape)
        self._last = np.zeros(self.shape)
        self._held = np.zeros(self.shape)
        self.excess = np.zeros(self.shape)  # e(k) of the last step, samples
        self.reset()

    def reset(self) -> None:
        """Forget every message: no link has delivered one yet."""
        self._ring[...] = 0.0
        self._best[...] = np.inf
        self._last[...] = -1.0
        self._held[...] = 0.0
        self.excess[...] = 0.0
        self._k = 0

    def step(self, speed: np.ndarray, seq: np.ndarray) -> np.ndarray:
        """Take sample k's sender speeds (m/s) and held sequence numbers; returns h(k) (a view, valid until the
        next step) and sets :attr:`excess` to e(k)."""
        k, reach = self._k, self.reach
        self._ring[k % reach] = speed
        valid = seq >= 0
        np.minimum(self._best, np.where(valid, k - seq, np.inf), out=self._best)
        self.excess[...] = np.where(valid, k - seq - self._best, 0.0)
        changed = valid & (seq != self._last)
        source = (k - np.minimum(self.excess, reach - 1)).astype(np.int64) % reach  # as in held_speed
        arrived = np.take_along_axis(self._ring.reshape(reach, -1), source.reshape(1, -1), axis=0)
        self._held[...] = np.where(changed, arrived.reshape(self.shape), np.where(valid, self._held, speed))
        self._last[...] = seq
        self._k += 1
        return self._held
