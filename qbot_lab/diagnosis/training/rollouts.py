"""DAgger's data: fresh rollouts from a platform's simulator, where the novice and the expert disagree, the
network inputs and expert targets of the chosen samples, and the record of them (``aggregate-NNN.json``) from
which a resumed training rebuilds its aggregate by re-simulating the recorded seeds."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from qbot_lab.data.dataset import run_seed
from qbot_lab.data.platforms import platform_of, simulator
from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert
from qbot_lab.diagnosis.novice.causal import Novice, causal_windows, expert_targets
from qbot_lab.runs import Run, write_bytes

if TYPE_CHECKING:
    from qbot_lab.sim.config import ExperimentConfig

__all__ = ["rollouts", "simulate_groups", "rollout_driver", "expert_decisions", "disagreement", "training_samples",
           "record_aggregate", "replay_aggregate"]


def rollouts(config: ExperimentConfig | tuple[ExperimentConfig, ...], classes: Sequence[str], count: int, seed: int,
             epoch: int, driver: Novice | None = None, threads: int = 2, executor=None) -> list[Run]:
    """``count`` fresh runs for DAgger epoch ``epoch`` (classes in turn; seeds never shared with a dataset's);
    with a ``driver`` novice, each platoon is driven by its held decisions through the mitigation policies.
    ``config`` may be a tuple of tiers: each run is simulated in tier ``seed % len(config)``. ``threads``: MuJoCo
    batch threads; ``executor``: an entered :mod:`~qbot_lab.data.executors` engine that simulates them instead
    (a worker's share on one thread). Any count and engine give the same runs."""
    groups = []
    for c, label in enumerate(classes):
        seeds = [run_seed(seed, 1000 + epoch, i) for i in range(c, count, len(classes))]
        if seeds:
            groups.append((label, seeds))
    return [run for runs in simulate_groups(config, groups, driver, threads, executor) for run in runs]


def simulate_groups(config: ExperimentConfig | tuple[ExperimentConfig, ...], groups: Sequence[tuple[str, list[int]]],
                    driver: Novice | None, threads: int, executor=None) -> list[list[Run]]:
    """Per group (a class label and its seeds), its runs in seed order, each in its tier (``seed % len(config)``
    of a tuple of tiers), simulated here on ``threads`` MuJoCo threads or by ``executor``, each worker a share
    of every batch."""
    tiers = config if isinstance(config, tuple) else (config,)
    tasks = []
    for label, seeds in groups:
        for t, tier in enumerate(tiers):
            chosen = [s for s in seeds if s % len(tiers) == t]
            if chosen:
                tasks.append((tier.replace(fault={"name": label}), chosen, driver))
    if executor is None:
        done = dict(_simulate_task((*task, threads)) for task in tasks)
    else:
        shares = max(1, getattr(executor, "workers", 1))
        split = [(tier, seeds[i::shares], driver, 1) for tier, seeds, driver in tasks for i in range(shares)
                 if seeds[i::shares]]
        done = dict(executor.map_unordered(_simulate_task, split))
    runs = {seed: run for seeds, batch in done.items() for seed, run in zip(seeds, batch)}
    return [[runs[s] for s in seeds] for _, seeds in groups]


def _simulate_task(task) -> tuple[tuple[int, ...], list[Run]]:
    """One batch of runs (an executor's task): ``(config, seeds, driver, threads)`` -> (seeds, runs)."""
    config, seeds, driver, threads = task
    return tuple(seeds), _simulate(config, seeds, driver, threads)


def _simulate(config: ExperimentConfig, seeds: Sequence[int], driver: Novice | None, threads: int) -> list[Run]:
    if driver is None:
        return simulator(platform_of(config), threads=threads)(config, seeds)
    import functools

    from qbot_lab.diagnosis.novice.online import OnlineClassifier
    from qbot_lab.loop.engine import run_closed_loop
    from qbot_lab.loop.drivers import ClassifierDriver

    online = functools.partial(OnlineClassifier, driver, config.platoon.robots)
    driving = ClassifierDriver(online, "novice", config.sim.sample_time)
    return run_closed_loop(config, seeds, driving, threads=threads).runs


def rollout_driver(out: Path, epoch: int, in_the_loop: bool) -> Novice | None:
    """The novice in charge of epoch ``epoch``'s rollouts: the one trained before it (None: nobody)."""
    return Novice.load(out, "novice_d0" if epoch == 1 else f"round-{epoch - 1:03d}") if in_the_loop else None


def expert_decisions(expert: TransmissibilityExpert, run: Run, window: int) -> np.ndarray:
    """At every sample k, the expert's decision on the window k - ``window`` .. k, which the novice's decision at
    k is compared with (-1 before the first full window and where the expert's norms are undefined)."""
    theirs = np.full(run.samples, -1)
    theirs[window:] = expert.decisions(run)[:-window]
    return theirs


def disagreement(expert: TransmissibilityExpert, novice: Novice, run: Run, norms: dict | None = None,
                 theirs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Samples where both decide, and where they differ: the novice at k against the expert on window k-w..k
    (the novice's decisions from its :meth:`~Novice.group_norms` ``norms`` on the run, and the expert's
    :func:`expert_decisions` ``theirs``, where given)."""
    w = novice.params.window
    ours = novice.decisions(run, norms)
    theirs = expert_decisions(expert, run, w) if theirs is None else theirs
    decided = (theirs >= 0) & (np.arange(run.samples) >= w)
    return decided, decided & (ours != theirs)


def training_samples(runs: Sequence[Run], expert: TransmissibilityExpert, novice: Novice,
             masks: Sequence[np.ndarray] | None = None, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Network inputs and expert targets of the chosen samples of runs (every ``stride``-th, or by mask)."""
    xs, ys = [], []
    for i, run in enumerate(runs):
        pick = masks[i] if masks is not None else np.arange(run.samples) % stride == 0
        if xs and not pick.any():  # nothing taken (most rollouts once the novice agrees): no windows, no estimates
            continue
        x = causal_windows(run, novice.specs, novice.params.ages, np.flatnonzero(pick))
        xs.append(x.astype(np.float32))  # float32: the networks' precision, half the memory
        ys.append(expert_targets(expert, run)[:, pick])
    return np.concatenate(xs, axis=1), np.concatenate(ys, axis=1)


def record_aggregate(out: Path, epoch: int, runs: Sequence[Run], masks: Sequence[np.ndarray]) -> None:
    """Write ``aggregate-NNN.json``: per rollout of epoch ``epoch``, its seed, class and the samples taken."""
    write_bytes(out / f"aggregate-{epoch:03d}.json", json.dumps(
        [{"seed": r.meta["seed"], "label": r.label, "samples": np.flatnonzero(m).tolist()}
         for r, m in zip(runs, masks)]).encode())


def replay_aggregate(out: Path, epoch: int, config: ExperimentConfig | tuple[ExperimentConfig, ...], expert, novice,
                     in_the_loop: bool = False, threads: int = 2, executor=None) -> tuple[np.ndarray, np.ndarray]:
    """Re-create the samples epoch ``epoch`` aggregated (its rollouts are re-simulated from their seeds, on
    ``threads`` MuJoCo threads or by ``executor``, driven by the novice that drove them if they were in the
    loop)."""
    driver = rollout_driver(out, epoch, in_the_loop)
    records = json.loads((out / f"aggregate-{epoch:03d}.json").read_text())
    groups = [[r for r in records if r["label"] == label] for label in dict.fromkeys(r["label"] for r in records)]
    simulated = simulate_groups(config, [(g[0]["label"], [r["seed"] for r in g]) for g in groups], driver, threads,
                                executor)
    runs, masks = [], []
    for group, batch in zip(groups, simulated):
        for r, run in zip(group, batch):
            mask = np.zeros(run.samples, dtype=bool)
            mask[r["samples"]] = True
            runs.append(run)
            masks.append(mask)
    return training_samples(runs, expert, novice, masks=masks)
