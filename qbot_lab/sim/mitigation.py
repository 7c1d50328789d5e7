"""What a platoon is told to do when a fault is diagnosed: per run and robot, which followers stop trusting their
V2V link and follow from range, how old a message may be before it is discarded, and how much the platoon
widens its gap and slows. :meth:`qbot_lab.sim.experiment.Experiment.step` carries it out; the policies that fill
it in from a decision live in :mod:`qbot_lab.loop.policies`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Mitigation"]


@dataclass
class Mitigation:
    """The platoon's orders for ``runs`` runs of ``robots`` robots (robot 0 leads).

    Attributes
    ----------
    follow_range : ndarray of bool, shape (runs, robots)
        The follower ignores its link's payload and follows its predecessor from its depth reading.
    max_age : ndarray, shape (runs, robots)
        Oldest message (by its send time) the follower still uses, s; older ones are discarded and it follows
        from range (inf: every message is used).
    gap_scale : ndarray, shape (runs,)
        The range law's gap target as a multiple of the platoon's gap.
    speed_scale : ndarray, shape (runs,)
        The leader's reference speed is multiplied by it (the platoon slows).
    flagged : ndarray of bool, shape (runs, robots)
        The robot has been told that it is faulty (recorded for display; the platoon's orders above act on it).
    """

    follow_range: np.ndarray
    max_age: np.ndarray
    gap_scale: np.ndarray
    speed_scale: np.ndarray
    flagged: np.ndarray

    @classmethod
    def none(cls, runs: int, robots: int) -> Mitigation:
        """No orders: every follower follows its link, the platoon keeps its gap and speed."""
        return cls(follow_range=np.zeros((runs, robots), dtype=bool), max_age=np.full((runs, robots), np.inf),
                   gap_scale=np.ones(runs), speed_scale=np.ones(runs), flagged=np.zeros((runs, robots), dtype=bool))

    @property
    def active(self) -> np.ndarray:
        """Runs with any order in force, shape (runs,)."""
        return (self.follow_range.any(axis=1) | np.isfinite(self.max_age).any(axis=1) | (self.gap_scale != 1)
                | (self.speed_scale != 1) | self.flagged.any(axis=1))
