"""Shared fixtures: small configurations and a one-robot testbed driver."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.sim.config import ExperimentConfig
from qbot_lab.sim.testbed import Testbed


@pytest.fixture(scope="session")
def config() -> ExperimentConfig:
    return ExperimentConfig()


def drive(testbed: Testbed, seconds: float, v: float = 0.0, omega: float = 0.0, right_offset: float = 0.0):
    """Hold one set-point for ``seconds`` and return the measurements of every sample after t = 0."""
    shape = (testbed.runs, testbed.robots)
    offset = np.zeros(shape + (2,))
    offset[..., 1] = right_offset
    steps = int(round(seconds / testbed.config.sim.sample_time))
    return [testbed.advance(np.full(shape, v), np.full(shape, omega), offset) for _ in range(steps)]


@pytest.fixture
def one_robot(config) -> Testbed:
    testbed = Testbed(config.replace(platoon={"robots": 1}))
    testbed.reset()
    return testbed
