"""The online classifier: fed one 0.1 s sample at a time, it returns the current decision and the class norms.

It runs the novice's networks in numpy on ring buffers of the last ``history`` samples and the last
``window + 1`` squared residuals, so a step costs a handful of small matrix products and never looks at a
future sample. Its decisions equal :meth:`qbot_lab.diagnosis.novice.Novice.decisions` on the whole run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qbot_lab.diagnosis.expert import Site
from qbot_lab.diagnosis.novice import Novice

__all__ = ["OnlineDecision", "OnlineClassifier"]


@dataclass(frozen=True)
class OnlineDecision:
    """One step's output: the decided class, its index, every class's residual norm, and the located robot."""

    label: str
    index: int
    norms: np.ndarray
    robot: int


class OnlineClassifier:
    """Streaming fault classification with a trained :class:`Novice`.

    Parameters
    ----------
    novice : Novice
        Trained and calibrated.
    robots : int
        Robots in the platoon (the sample size of :meth:`step`).
    """

    def __init__(self, novice: Novice, robots: int = 3):
        net = novice.net
        self.classes = novice.classes_
        self.history, self.window, self.robots = novice.params.history, novice.params.window, robots
        self._weights = [w.detach().numpy().astype(np.float64) for w in net.weights]
        self._biases = [b.detach().numpy().astype(np.float64) for b in net.biases]
        self._x_mean, self._x_std = net.x_mean.numpy().astype(np.float64), net.x_std.numpy().astype(np.float64)
        self._y_mean, self._y_std = net.y_mean.numpy()[:, 0, 0].astype(np.float64), net.y_std.numpy()[:, 0, 0]
        index = {f"{kind}{i + 1}": k * robots + i for k, kind in enumerate("vw") for i in range(robots)}
        self._inputs = np.array([[index[name] for name in spec.inputs] for spec in novice.specs])
        self._outputs = np.array([index[spec.output] for spec in novice.specs])
        groups = list(dict.fromkeys(spec.site for spec in novice.specs))
        self._group_of = np.zeros((len(groups), len(novice.specs)))
        for g, spec in enumerate(novice.specs):
            self._group_of[groups.index(spec.site), g] = spec.weight
        detectors = novice.detectors
        self._targets = novice.detector_targets
        self._detector_rows = [groups.index(d) for d in detectors]
        self._levels = np.asarray(novice.detector_levels_)
        self._class_rows = np.array([[groups.index(Site(c, t)) for t in self._targets] for c in self.classes])
        self.reset()

    def reset(self) -> None:
        """Forget everything: the platoon starts at rest."""
        self._signals = np.zeros((2 * self.robots, self.history))
        self._squares = np.zeros((len(self._outputs), self.window + 1))
        self._k = 0

    def step(self, v: np.ndarray, yaw_rate: np.ndarray) -> OnlineDecision:
        """Take one sample (forward speeds in m/s, yaw rates in rad/s, one per robot) and decide."""
        self._signals = np.roll(self._signals, -1, axis=1)
        self._signals[:, -1] = np.concatenate([v, yaw_rate])
        x = self._signals[self._inputs].reshape(len(self._outputs), 1, -1)  # (G, 1, inputs * history)
        h = (x - self._x_mean) / self._x_std
        last = len(self._weights) - 1
        for i, (w, b) in enumerate(zip(self._weights, self._biases)):
            h = h @ w + b
            if i < last:
                h = np.tanh(h)
        estimate = h[:, 0, 0] * self._y_std + self._y_mean
        residual = self._signals[self._outputs, -1] - estimate
        self._squares[:, self._k % (self.window + 1)] = residual**2
        self._k += 1
        norms = self._group_of @ np.sqrt(self._squares.sum(axis=1))
        located = int(np.argmax(norms[self._detector_rows] / self._levels))
        class_norms = norms[self._class_rows[:, located]]
        index = int(np.argmin(class_norms))
        return OnlineDecision(self.classes[index], index, class_norms, self._targets[located])
