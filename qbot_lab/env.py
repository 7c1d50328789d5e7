"""A single platoon run in Gymnasium's conventions, for plugging in your own controller or online classifier.

>>> env = PlatoonEnv()
>>> obs, info = env.reset(seed=0)
>>> while True:
...     obs, reward, terminated, truncated, info = env.step()   # None: the platoon law drives
...     if truncated:
...         break
>>> run = env.record()

No Gymnasium install is needed; the signatures are Gymnasium's (``reset(*, seed, options)``,
``step(action) -> (obs, reward, terminated, truncated, info)``), so wrapping it in ``gymnasium.Env`` is a few lines.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .config import ExperimentConfig
from .experiment import Experiment, Observation
from .runs import Run

__all__ = ["PlatoonEnv"]


class PlatoonEnv:
    """One platoon run, one 0.1 s sample per :meth:`step`.

    Observations are dicts of numpy arrays: ``t`` (s), ``v`` and ``yaw_rate`` (robots,) in m/s and rad/s,
    ``v_ref`` (m/s) and ``received`` (robots,): the desired speed each robot holds until the next sample.

    An action is ``None`` (each robot tracks what it received), an array (robots,) of desired speeds in m/s,
    or an array (robots, 2) of desired (speed in m/s, turn rate in rad/s). The reward is always 0: the testbed
    has no task reward; ``truncated`` turns true at the end of the configured duration.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, config: ExperimentConfig | None = None, robot_xml: Path | None = None):
        self.config = config if config is not None else ExperimentConfig()
        self._experiment = Experiment(self.config, runs=1, robot_xml=robot_xml)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start a new run; without a seed, one is drawn from fresh OS entropy and reported in ``info``."""
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        obs = self._experiment.reset([seed])
        return self._obs(obs), {"seed": seed, "fault": self._experiment.fault_params[0]}

    def step(self, action: np.ndarray | None = None) -> tuple[dict, float, bool, bool, dict]:
        """Advance 0.1 s under ``action`` (see the class docstring)."""
        v_des = omega_des = None
        if action is not None:
            action = np.asarray(action, dtype=float)
            robots = self.config.platoon.robots
            if action.shape == (robots,):
                v_des = action[None]
            elif action.shape == (robots, 2):
                v_des, omega_des = action[None, :, 0], action[None, :, 1]
            else:
                raise ValueError(f"action must have shape ({robots},) or ({robots}, 2), got {action.shape}")
            if not np.all(np.isfinite(action)):
                raise ValueError("action holds non-finite values")
        obs = self._experiment.step(v_des, omega_des)
        return self._obs(obs), 0.0, False, self._experiment.done, {}

    def record(self) -> Run:
        """The finished run as a :class:`Run`."""
        return self._experiment.records()[0]

    @staticmethod
    def _obs(obs: Observation) -> dict[str, np.ndarray]:
        return {"t": np.float64(obs.time), "v": obs.v[0], "yaw_rate": obs.yaw_rate[0], "v_ref": obs.v_ref[0],
                "received": obs.received[0]}
