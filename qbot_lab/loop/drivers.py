"""Who decides in the closed loop: each driver turns what the platoon shows, sample by sample, into one held
:class:`~qbot_lab.loop.policies.Decision` per run.

``none`` never decides a fault; ``oracle`` knows each run's true class and member from the fault's onset (the
one driver that reads labels, for comparison); a :class:`ClassifierDriver` runs a trained novice online on the
measured speeds and yaw rates. A classifier's decision is held: it acts only once its first residual window is
full and then changes only after the classifier has returned the same class for ``hold`` s.

By default a fault decision, once held, is latched for the rest of the run. The policy it starts changes the
platoon law the classifier was trained on: a follower on range no longer tracks its messages, which is what FDI
looks like, so what the classifier returns afterwards is no evidence about the fault (unlatched, the novices
confirmed motor and delay faults correctly, then read their own policies as FDI within 2-11 s). The faults of this
experiment persist once they start; a latched decision is the fault flag a real platoon keeps until someone
clears it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from qbot_lab.errors import QbotLabError
from qbot_lab.loop.policies import Decision, RangeOnly
from qbot_lab.sim.experiment import Observation

__all__ = ["Driver", "NoMitigation", "Oracle", "ClassifierDriver", "HOLD"]

#: Default hold time of a classifier's decision in s.
HOLD = 2.0


class Driver:
    """Subclass and implement :meth:`reset` and :meth:`decide` (causal: it sees samples up to now only)."""

    name = "driver"

    def reset(self, runs: int) -> None:
        """Forget everything before a new batch of ``runs`` runs."""

    def decide(self, observation: Observation) -> list[Decision]:
        """The held decision of every run after this sample."""
        raise NotImplementedError


class NoMitigation(Driver):
    """Never decides a fault: the platoon is left as it is."""

    name = "none"

    def reset(self, runs):
        self._decisions = [Decision("none")] * runs

    def decide(self, observation):
        return self._decisions


class Oracle(Driver):
    """The true class and member of each run, from the fault's onset (given, not observed)."""

    name = "oracle"

    def __init__(self, onset: float = 0.0):
        self.truth: list[Decision] = []
        self.onset = onset

    def tell(self, truth: Sequence[Decision]) -> None:
        """The runs' true classes and members (called by the closed loop after it draws the faults)."""
        self.truth = list(truth)
        self._before = [Decision("none")] * len(self.truth)  # one list until the onset, as drivers hand back

    def reset(self, runs):
        if runs != len(self.truth):
            raise QbotLabError(f"the oracle knows {len(self.truth)} runs, not {runs}")

    def decide(self, observation):
        return self.truth if observation.time >= self.onset else self._before


class ClassifierDriver(Driver):
    """A classifier run online on every run of the batch in one step, its decision held for ``hold`` s.

    Parameters
    ----------
    online : callable
        ``online(runs=n)`` gives a fresh streaming classifier of ``n`` runs, such as
        ``functools.partial(OnlineClassifier, novice, robots)``
        (:class:`~qbot_lab.diagnosis.novice.online.OnlineClassifier`): ``step_runs(v, yaw_rate, gyro, seq=...)``
        (the loop feeds the encoders' and the gyros' yaw rates and the followers' message sequence numbers),
        ``classes``, ``window`` (samples); with a ``detector``, its ``alarms``, and a run's decisions act only
        once it has raised one; with a ``rejector`` (an online unknown answer), its ``evidence_ready`` and
        ``unknown``, and a fault decision waits for the evidence, then is ``unknown`` (every follower on range)
        where the answer says so. It is called at
        every :meth:`reset`, so a novice in training is used with its weights of the moment.
    name : str
        The driver's name in results (``novice_d0``, ``dagger``).
    sample_time : float
        The platoon's sample time in s.
    hold : float
        Time in s a new class must persist before the held decision takes it.
    latch : bool
        Keep a fault decision, once held, for the rest of the run (see the module's docstring).
    """

    def __init__(self, online, name: str, sample_time: float, hold: float = HOLD, latch: bool = True):
        self.make, self.name, self.latch = online, name, latch
        self.hold = max(1, int(round(hold / sample_time)))

    def reset(self, runs):
        self._online = self.make(runs=runs)
        self._k = 0
        self._held = [Decision("none")] * runs
        self._candidate = np.zeros(runs, dtype=int)
        self._candidate_robot = np.zeros(runs, dtype=int)
        self._streak = np.zeros(runs, dtype=int)

    def decide(self, observation):
        index, robot, _ = self._online.step_runs(observation.v, observation.yaw_rate, observation.gyro,
                                                 seq=observation.msg_seq)
        # with a calibrated detector, a run is healthy to the driver until its first alarm
        detected = self._online.alarms >= 0 if getattr(self._online, "detector", None) is not None else None
        self._k += 1
        same = (index == self._candidate) & (robot == self._candidate_robot)
        self._streak = np.where(same, self._streak + 1, 1)
        self._candidate, self._candidate_robot = index, robot
        if self._k < self._online.window:  # the first residual window is not full yet
            return self._held
        classes = self._online.classes
        # with an unknown answer, a fault decision waits for the evidence it judges
        judged = getattr(self._online, "rejector", None) is not None
        ready, unknown = (self._online.evidence_ready, self._online.unknown) if judged else (None, None)
        for run in np.flatnonzero(self._streak >= self.hold):
            if (self.latch and self._held[run].label != "none") or (detected is not None and not detected[run]) \
                    or (judged and not ready[run]):
                continue
            decided = Decision(RangeOnly.fault if judged and unknown[run] else classes[index[run]], int(robot[run]))
            if decided != self._held[run]:
                self._held = list(self._held)
                self._held[run] = decided
        return self._held
