"""The platoon experiment of paper Section 8: reference to qbot1, each follower tracks the speed it receives.

:class:`Experiment` runs a batch of runs sample by sample (reset / step, the loop a Gymnasium environment or a
user's own controller drives); :func:`simulate` runs it to the end and returns :class:`~qbot_lab.runs.Run`
records.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .config import ExperimentConfig, to_mapping
from .faults import get_fault
from .paths import ROBOT_XML, asset_path
from .runs import Run
from .seeding import check_seed, streams
from .signals import band_limited_noise
from .sim.scene import file_digest
from .sim.testbed import Measurement, Testbed

__all__ = ["Observation", "Experiment", "simulate"]


@dataclass(frozen=True)
class Observation:
    """What the platoon shows at one sample, for ``runs`` runs.

    Attributes
    ----------
    time : float
        Simulation time in s.
    v, yaw_rate : ndarray, shape (runs, robots)
        Measured forward speeds (m/s) and turn rates (rad/s).
    v_ref : ndarray, shape (runs,)
        qbot1's desired speed at this sample in m/s.
    received : ndarray, shape (runs, robots)
        The desired speed each robot holds from now to the next sample: the reference for qbot1, the last
        message from its predecessor for the others (m/s).
    pose : ndarray, shape (runs, robots, 3)
        True x, y (m) and heading (rad).
    """

    time: float
    v: np.ndarray
    yaw_rate: np.ndarray
    v_ref: np.ndarray
    received: np.ndarray
    pose: np.ndarray


class Experiment:
    """Runs of the velocity-following platoon, stepped together one 0.1 s sample at a time.

    Parameters
    ----------
    config : ExperimentConfig
        The experiment's configuration.
    runs : int
        How many runs to step together (one per seed given to :meth:`reset`).
    threads : int
        MuJoCo batch threads; any count gives the same bits.
    robot_xml : Path, optional
        A robot MJCF to use instead of the packaged QBot 2e.
    """

    def __init__(self, config: ExperimentConfig, runs: int = 1, threads: int = 1, robot_xml: Path | None = None):
        self.config = config
        self.robot_xml = Path(robot_xml) if robot_xml is not None else asset_path(ROBOT_XML)
        self.testbed = Testbed(config, runs=runs, threads=threads, robot_xml=self.robot_xml)
        self.fault = get_fault(config.fault.name)
        self.samples = config.sim.samples
        self.times = np.arange(self.samples) * config.sim.sample_time
        self._k = -1

    @property
    def runs(self) -> int:
        """Number of runs stepped together."""
        return self.testbed.runs

    @property
    def done(self) -> bool:
        """True once the last sample of the run has been observed."""
        return self._k >= self.samples - 1

    def reset(self, seeds: Sequence[int]) -> Observation:
        """Start one run per seed; returns the observation at t = 0."""
        seeds = [check_seed(s) for s in seeds]
        if len(seeds) != self.runs:
            raise ValueError(f"need {self.runs} seeds, got {len(seeds)}")
        self.seeds = seeds
        rngs = [streams(seed) for seed in seeds]
        ref = self.config.reference
        self.v_ref = np.stack(
            [
                band_limited_noise(r["reference"], duration=self.config.sim.duration, amplitude=ref.amplitude,
                                   period=ref.period)(self.times)
                for r in rngs
            ]
        )
        self.fault_params = [self.fault.draw(r["fault"]) for r in rngs]
        shape = (self.runs, self.testbed.robots, self.samples)
        self._log = {"v": np.zeros(shape), "yaw_rate": np.zeros(shape), "v_des": np.zeros(shape),
                     "pose": np.zeros(shape + (3,))}
        self._k = 0
        return self._observe(self.testbed.reset())

    def step(self, v_des: np.ndarray | None = None, omega_des: np.ndarray | None = None) -> Observation:
        """Advance one sample period.

        By default each robot tracks what it received (the platoon law); pass ``v_des`` (runs, robots) in m/s
        and/or ``omega_des`` (runs, robots) in rad/s to drive the robots with a controller of your own.
        """
        if self._k < 0:
            raise RuntimeError("call reset() before step()")
        if self.done:
            raise RuntimeError(f"the run has ended at {self.config.sim.duration} s; call reset()")
        v = self._received if v_des is None else np.broadcast_to(np.asarray(v_des, dtype=float), self._received.shape)
        omega = np.zeros_like(v) if omega_des is None else np.broadcast_to(np.asarray(omega_des, dtype=float), v.shape)
        self._log["v_des"][:, :, self._k] = v
        measurement = self.testbed.advance(v, omega)
        self._k += 1
        return self._observe(measurement)

    def _observe(self, m: Measurement) -> Observation:
        k = self._k
        for name in ("v", "yaw_rate", "pose"):
            self._log[name][:, :, k] = getattr(m, name)
        # V2V: each follower receives its predecessor's measured speed at this sample (a pass-through link).
        received = np.empty_like(m.v)
        received[:, 0] = self.v_ref[:, k]
        received[:, 1:] = m.v[:, :-1]
        self._received = received
        if self.done:
            self._log["v_des"][:, :, k] = received
        return Observation(time=m.time, v=m.v, yaw_rate=m.yaw_rate, v_ref=self.v_ref[:, k], received=received,
                           pose=m.pose)

    def records(self) -> list[Run]:
        """The finished runs as :class:`Run` records (one per seed)."""
        if not self.done:
            raise RuntimeError("the runs are not finished")
        return [
            Run(t=self.times.copy(), v=self._log["v"][i], yaw_rate=self._log["yaw_rate"][i], v_ref=self.v_ref[i],
                v_des=self._log["v_des"][i], pose=self._log["pose"][i], label=self.fault.name, meta=self._meta(i))
            for i in range(self.runs)
        ]

    def _meta(self, i: int) -> dict[str, Any]:
        import mujoco

        return {
            "seed": self.seeds[i],
            "config": to_mapping(self.config),
            "fault": {"name": self.fault.name, **self.fault_params[i]},
            "robots": [f"qbot{j + 1}" for j in range(self.testbed.robots)],
            "model": {"robot_xml": self.robot_xml.name, "sha256": file_digest(self.robot_xml)},
            "versions": {"qbot_lab": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__},
        }


def simulate(
    config: ExperimentConfig,
    seeds: Sequence[int],
    *,
    threads: int = 1,
    robot_xml: Path | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[Run]:
    """Simulate one run per seed, all stepped together, and return their records.

    ``progress``, if given, is called with the number of samples advanced after each sample.
    """
    experiment = Experiment(config, runs=len(seeds), threads=threads, robot_xml=robot_xml)
    experiment.reset(seeds)
    while not experiment.done:
        experiment.step()
        if progress is not None:
            progress(1)
    return experiment.records()
