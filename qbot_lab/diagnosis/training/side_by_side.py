"""Two trainings on the same D0 at once, in two processes, the second starting from the first's D0 stage.

A DAgger training alternates work that fills every core (the rollouts' simulations) with work that fills about one
(labelling, retraining, calibration, validation). Two trainings side by side fill each other's gaps: the
reproduction's design-rollout and lab-rollout models share D0, its experts and the D0 novice, so the second starts
(:func:`~qbot_lab.diagnosis.training.dagger.start_from`) as soon as the first has saved its D0 stage, and from then
on both run their DAgger epochs together, each on half the cores, until one ends: the other then has them all from
its next epoch. Each training gives the same files as it would alone: nothing random depends on the process it runs
in, nor on its number of threads.
"""

from __future__ import annotations

import queue
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from qbot_lab.diagnosis.training.config import TrainingConfig

__all__ = ["TrainingJob", "train_side_by_side"]

_D0_SAVED = "\0d0-saved"


@dataclass(frozen=True)
class TrainingJob:
    """One training: its ``name`` (in the lines it prints), D0's dataset folder, the experiment configuration,
    the model folder, the settings, and the model folder whose D0 stage it starts from (None: its own)."""

    name: str
    data: Path
    config: Any
    out: Path
    settings: TrainingConfig
    start_from: Path | None = None


def _train(job: TrainingJob, cores: int, messages: Any, alone: Any) -> None:
    """Worker side: ``job``'s training, torch on all ``cores`` until its D0 stage is saved (on half of them for a job
    that starts from another's) and on half after, its simulations on half, and everything on all of them from the
    first DAgger epoch that starts once ``alone`` (an event) is set; numpy's BLAS on one thread throughout
    (:mod:`qbot_lab.blas`); its lines go to ``messages`` as (name, text), the D0 stage's end as (name, _D0_SAVED)."""
    import torch
    from threadpoolctl import threadpool_limits

    from qbot_lab.blas import one_thread
    from qbot_lab.data.dataset import Dataset
    from qbot_lab.diagnosis.training.dagger import start_from, train

    def use(count: int) -> int:
        torch.set_num_threads(count)
        threadpool_limits(count, user_api="openmp")
        return count

    shared = max(1, cores // 2)

    def d0_saved() -> None:
        messages.put((job.name, _D0_SAVED))
        use(shared)

    def epoch_threads() -> int:  # the other training has ended: its cores are free
        return use(cores) if alone.is_set() else shared

    use(cores if job.start_from is None else shared)
    if job.start_from is not None:
        start_from(job.start_from, job.out)
    with one_thread():
        train(list(Dataset(job.data)), job.config, job.out, job.settings,
              progress=lambda text: messages.put((job.name, text)), d0_saved=d0_saved, threads=shared,
              epoch_threads=epoch_threads)


def train_side_by_side(first: TrainingJob, second: TrainingJob, cores: int, say: Callable[[str], None],
                       finished: Callable[[str], None]) -> None:
    """Run ``first``, and ``second`` (which starts from ``first``'s D0 stage) once that stage is saved, each in
    its own process: ``first`` on ``cores`` threads until then, each on half of them after (a thread pool that
    shares its cores with another process waits on its slowest thread), and the one left on all of them from
    its next DAgger epoch once the other has ended. ``say`` gets their lines prefixed with their names,
    ``finished`` each name as its training ends. An error in either stops the other (both resume from their
    last saved epoch) and is raised here."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("spawn")
    with context.Manager() as manager, ProcessPoolExecutor(2, mp_context=context) as pool:
        messages, alone = manager.Queue(), manager.Event()
        running = {pool.submit(_train, first, cores, messages, alone): first.name}

        def relay(wait: float) -> None:
            while True:
                try:
                    name, text = messages.get(timeout=wait) if wait else messages.get_nowait()
                except queue.Empty:
                    return
                wait = 0.0
                if text == _D0_SAVED and name == first.name:
                    say(f"  [{second.name}] starts from {first.name}'s D0 stage")
                    running[pool.submit(_train, second, cores, messages, alone)] = second.name
                elif text != _D0_SAVED:
                    say(f"  [{name}] {text}")

        while running:
            ended = [future for future in running if future.done()]
            relay(0.0 if ended else 0.5)
            for future in ended:
                name = running.pop(future)
                if future.exception() is not None:
                    for process in multiprocessing.active_children():  # the other training, the manager
                        process.terminate()
                    raise future.exception()
                finished(name)
                alone.set()
                for other in running.values():
                    say(f"  [{other}] goes on alone: on {cores} threads from its next DAgger epoch")
