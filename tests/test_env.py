"""The step-by-step API in Gymnasium's conventions."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.sim.env import PlatoonEnv
from qbot_lab.sim.experiment import simulate


@pytest.fixture
def env(config):
    return PlatoonEnv(config.replace(sim={"duration": 5.0}))


def test_default_actions_reproduce_simulate(env, config):
    obs, info = env.reset(seed=9)
    assert info["seed"] == 9 and obs["v"].shape == (3,)
    steps = 0
    while True:
        obs, reward, terminated, truncated, info = env.step()
        steps += 1
        assert reward == 0.0 and not terminated
        if truncated:
            break
    assert steps == 50
    expected = simulate(config.replace(sim={"duration": 5.0}), [9])[0]
    assert np.array_equal(env.record().v, expected.v)


def test_a_users_controller_drives_the_robots(env):
    env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(np.array([0.1, 0.0, -0.1]))
    assert obs["v"] == pytest.approx([0.1, 0.0, -0.1], abs=0.002)
    for _ in range(10):
        obs, *_ = env.step(np.array([[0.0, 0.5], [0.0, 0.0], [0.0, -0.5]]))
    assert obs["yaw_rate"] == pytest.approx([0.5, 0.0, -0.5], abs=0.02)


def test_bad_actions_and_stepping_past_the_end(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(4))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([np.nan, 0, 0]))
    for _ in range(50):
        env.step()
    with pytest.raises(RuntimeError, match="ended"):
        env.step()


def test_reset_without_seed_reports_the_seed_it_drew(env):
    _, info = env.reset()
    assert isinstance(info["seed"], int)


def test_reset_without_seed_continues_the_environments_generator(config):
    """reset() after reset(seed=s) draws from a stream seeded by s: a sequence of resets is reproducible."""
    seeds = []
    for _ in range(2):
        env = PlatoonEnv(config.replace(sim={"duration": 1.0}))
        env.reset(seed=5)
        seeds.append([env.reset()[1]["seed"] for _ in range(3)])
    assert seeds[0] == seeds[1] and len(set(seeds[0])) == 3


def test_gymnasium_env_checker_passes(config):
    gymnasium = pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    env = PlatoonEnv(config.replace(sim={"duration": 2.0}))
    assert isinstance(env, gymnasium.Env)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    check_env(env, skip_render_check=True)
    env.close()
