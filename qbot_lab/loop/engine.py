"""The classifier in the loop: every class run under each driver, the driver's held decision carried out by the
class' policy at every sample, and the platoon's spacing scored.

At sample k the driver sees the observation of sample k and decides; the policy's orders then act over the
sample period k .. k + 1 (:meth:`~qbot_lab.sim.experiment.Experiment.step`), so a decision never depends on
what it causes. The followers carry the range sensor (``range.enabled``) in every driver's runs, ``none``
included, so the drivers differ by their decisions alone.

Scores per class and driver, over runs, followers and samples:

- ``spacing_rms``: RMS in m of each follower's centre distance to its predecessor minus the gap in force (the
  platoon's starting gap, times a policy's gap scale);
- ``closest``: the smallest bumper-to-bumper gap in m (centre distance minus two base radii);
- ``collisions``: runs in which any two neighbours touched (a bumper gap at or below 0);
- ``correct_decisions``: the share of samples, from the first full residual window on, at which the held
  decision is the run's true class, or ``unknown`` for a fault the classifier was not trained on (``none``
  never decides a fault; ``oracle`` is right by construction, naming even such a fault);
- ``mitigated``: runs in which the driver ordered a mitigation at any sample (on healthy runs, each one a
  platoon slowed or widened for nothing).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from qbot_lab.loop.drivers import Driver, Oracle
from qbot_lab.loop.policies import Decision, act
from qbot_lab.runs import Run, fault_member

__all__ = ["LoopRuns", "run_closed_loop", "spacing_errors", "loop_scores", "loop_seeds"]


@dataclass
class LoopRuns:
    """A batch of closed-loop runs: the records, each sample's held decisions and the gap scale in force."""

    runs: list[Run]
    decisions: list[list[Decision]]  # per sample, per run
    gap_scale: np.ndarray  # (runs, samples)
    base_radius: float  # m


def loop_seeds(seed: int, label: str, count: int) -> list[int]:
    """Held-out seeds of the closed loop's runs of class ``label`` (never a dataset's)."""
    from qbot_lab.data.dataset import run_seed

    return [run_seed(seed, f"closed-loop/{label}", i) for i in range(count)]


def run_closed_loop(config, seeds: Sequence[int], driver: Driver, threads: int = 1) -> LoopRuns:
    """Runs of ``config`` (its fault class) with ``driver`` deciding and the policies acting, one per seed."""
    from qbot_lab.sim.experiment import Experiment

    config = config.replace(range={"enabled": True})
    experiment = Experiment(config, runs=len(seeds), threads=threads)
    observation = experiment.reset(seeds)
    if isinstance(driver, Oracle):
        label = config.fault.name
        driver.tell([Decision(label, fault_member(params)) for params in experiment.fault_params])
    driver.reset(len(seeds))
    robots = config.platoon.robots
    decisions = [driver.decide(observation)]
    gaps = [np.ones(len(seeds))]
    held, plan, orders = None, None, None
    while not experiment.done:
        if decisions[-1] is not held:  # drivers hand back the same list while no decision changes
            held = decisions[-1]
            plan = act(held, robots)
            orders = plan if plan.active.any() else None  # no orders: the platoon law as it is
        observation = experiment.step(mitigation=orders)
        decisions.append(driver.decide(observation))
        gaps.append(plan.gap_scale)
    radius = float(experiment.testbed.model.geom("qbot1/base").size[0])
    return LoopRuns(experiment.records(), decisions, np.stack(gaps, axis=1), radius)


def spacing_errors(batch: LoopRuns) -> tuple[np.ndarray, np.ndarray]:
    """(spacing error, bumper gap) per run, follower and sample, in m."""
    pose = np.stack([run.pose for run in batch.runs])  # (runs, robots, samples, 3)
    centre = np.linalg.norm(pose[:, :-1, :, :2] - pose[:, 1:, :, :2], axis=-1)
    spacing = batch.runs[0].meta["config"]["platoon"]["spacing"]
    return centre - spacing * batch.gap_scale[:, None, :], centre - 2 * batch.base_radius


def loop_scores(batch: LoopRuns, window: int, truth: str | None = None) -> dict[str, float]:
    """The five scores of one class under one driver (see the module's docstring); ``truth``: the decision that is
    right (default: the runs' class; ``unknown`` for a fault the driver's classifier was not trained on)."""
    error, bumper = spacing_errors(batch)
    truth = batch.runs[0].label if truth is None else truth
    held = np.array([[d.label == truth for d in row] for row in batch.decisions])  # (samples, runs)
    acted = np.array([[d.label != "none" for d in row] for row in batch.decisions])
    return {"spacing_rms": float(np.sqrt(np.mean(error**2))), "closest": float(bumper.min()),
            "collisions": int(np.sum(bumper.min(axis=(1, 2)) <= 0.0)),
            "correct_decisions": float(held[window:].mean()), "mitigated": int(acted.any(axis=0).sum())}
