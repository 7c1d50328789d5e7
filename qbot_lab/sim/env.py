"""A single platoon run as a Gymnasium environment, for plugging in your own controller or online classifier.

>>> env = PlatoonEnv()
>>> obs, info = env.reset(seed=0)
>>> while True:
...     obs, reward, terminated, truncated, info = env.step(None)   # None: the platoon law drives
...     if truncated:
...         break
>>> run = env.record()

With Gymnasium installed (``pip install qbot_lab[gym]``) :class:`PlatoonEnv` is a ``gymnasium.Env`` with
``observation_space`` and ``action_space``, and passes ``gymnasium.utils.env_checker.check_env``; without it, it
is the same class with the same signatures (``reset(*, seed, options)``,
``step(action) -> (obs, reward, terminated, truncated, info)``) and no spaces.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.runs import Run
from qbot_lab.sim.config import ExperimentConfig
from qbot_lab.sim.experiment import Experiment, Observation

try:  # an optional extra: the environment works without it
    import gymnasium
    from gymnasium import spaces
except ImportError:  # pragma: no cover - exercised where gymnasium is absent
    gymnasium = spaces = None

__all__ = ["PlatoonEnv", "TOP_SPEED"]

#: The QBot 2e's top speed in m/s (the Kobuki base's 0.7 m/s): the bound of a desired-speed action.
TOP_SPEED = 0.7
#: Bounds of the observation space, well past what the motors can reach: speeds in m/s, turn rates in rad/s
#: (wheels at top speed in opposite directions turn the 0.235 m track at 6 rad/s).
SPEED_BOUND, YAW_RATE_BOUND = 1.5, 10.0


class PlatoonEnv(gymnasium.Env if gymnasium is not None else object):
    """One platoon run, one 0.1 s sample per :meth:`step`.

    Observations are dicts of float64 arrays: ``t`` (s), ``v`` and ``yaw_rate`` (robots,) in m/s and rad/s,
    ``v_ref`` (m/s) and ``received`` (robots,): the desired speed each robot holds until the next sample.

    An action is ``None`` (each robot tracks what it received), an array (robots,) of desired speeds in m/s
    (``action_space``: within the robot's top speed), or an array (robots, 2) of desired (speed in m/s, turn
    rate in rad/s). The reward is always 0: the testbed has no task reward; ``truncated`` turns true at the end
    of the configured duration.

    ``reset(seed=s)`` runs the experiment's seed ``s``; ``reset()`` without a seed draws the next run's seed from
    the environment's own generator (seeded by the last ``reset(seed=...)``), so a sequence of resets is
    reproducible from its first seed.
    """

    metadata: dict[str, Any] = {"render_modes": []}
    render_mode = None

    def __init__(self, config: ExperimentConfig | None = None, robot_xml: Path | None = None):
        self.config = config if config is not None else ExperimentConfig()
        self._experiment = Experiment(self.config, runs=1, robot_xml=robot_xml)
        robots = self.config.platoon.robots
        self._generator: np.random.Generator | None = None
        if spaces is not None:
            def box(bound, shape=(robots,), low=None):
                return spaces.Box(-bound if low is None else low, bound, shape=shape, dtype=np.float64)

            self.observation_space = spaces.Dict({
                "t": box(self.config.sim.duration, (), low=0.0), "v": box(SPEED_BOUND),
                "yaw_rate": box(YAW_RATE_BOUND), "v_ref": box(SPEED_BOUND, ()), "received": box(SPEED_BOUND)})
            self.action_space = spaces.Box(-TOP_SPEED, TOP_SPEED, shape=(robots,), dtype=np.float64)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start a new run (see the class docstring for how its seed is chosen)."""
        if seed is not None:
            self._generator = np.random.default_rng(seed)
            run_seed = int(seed)
        else:
            if self._generator is None:  # never seeded: the first seed comes from fresh OS entropy, once
                self._generator = np.random.default_rng()
            run_seed = int(self._generator.integers(0, 2**63))
        if gymnasium is not None:
            self._np_random = self._generator  # gymnasium's np_random is the same stream
        obs = self._experiment.reset([run_seed])
        return self._obs(obs), {"seed": run_seed, "fault": self._experiment.fault_params[0]}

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

    def close(self) -> None:
        """Nothing to release: the simulation holds no window, file or thread."""

    @staticmethod
    def _obs(obs: Observation) -> dict[str, np.ndarray]:
        return {"t": np.asarray(obs.time, dtype=np.float64), "v": obs.v[0], "yaw_rate": obs.yaw_rate[0],
                "v_ref": np.asarray(obs.v_ref[0], dtype=np.float64), "received": obs.received[0]}
