"""Shared fixtures: small configurations and a one-robot testbed driver.

The suite runs on every core (pytest-xdist; ``addopts`` in ``pyproject.toml``; ``-n 0`` runs it in one process):
each file on one worker, the slowest files first (:data:`SLOWEST_FIRST`) so that the workers finish together,
and one BLAS and OpenMP thread per process, since threads of two busy processes on two cores wait on each other
(a least-squares fit of the experts' measured 25 times slower so).
"""

from __future__ import annotations

import os

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")  # before numpy and torch are imported; the process pools inherit it

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from qbot_lab.sim.config import ExperimentConfig  # noqa: E402
from qbot_lab.sim.testbed import Testbed  # noqa: E402

#: Test files by their wall time on 2 cores, the longest first (the rest follow in their usual order).
SLOWEST_FIRST = ("test_reproduce.py", "test_reproduce_resume.py", "test_sweep.py", "test_cav.py", "test_dataset.py",
                 "test_novice.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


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
