"""The healthy platoon: followers track their predecessors, nobody collides, one seed gives one run."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.data.metrics import min_gaps, robot_diameter, tracking_lag, tracking_rms
from qbot_lab.sim.experiment import simulate

SEEDS = list(range(8))


@pytest.fixture(scope="module")
def runs(config):
    return simulate(config, SEEDS)


def test_runs_have_the_paper_time_grid(runs):
    for run in runs:
        assert run.samples == 501 and run.t[-1] == pytest.approx(50.0)
        assert run.v.shape == run.yaw_rate.shape == (3, 501)
        assert run.label == "none"


def test_followers_track_their_predecessors(runs):
    """Each follower reproduces its predecessor's speed two samples (0.2 s) later, within 0.01 m/s RMS."""
    for run in runs:
        lag = tracking_lag(run)
        assert lag[1:].tolist() == [0.2, 0.2], run.meta["seed"]
        aligned = tracking_rms(run, lag)
        assert np.all(aligned[1:] < 0.01), (run.meta["seed"], aligned)
        assert np.all(tracking_rms(run)[1:] < 0.04), "even without aligning, the error is a fraction of 0.15 m/s"


def test_leader_tracks_the_reference(runs):
    for run in runs:
        assert tracking_rms(run, tracking_lag(run))[0] < 0.02


def test_healthy_robots_drive_straight(runs):
    """Per-wheel motor tolerances leave at most a few encoder quanta of yaw rate (one is 0.0036 rad/s)."""
    for run in runs:
        assert np.abs(run.yaw_rate).max() < 0.02
        assert np.degrees(np.abs(run.pose[:, :, 2]).max()) < 1.0, "heading drift"
        assert np.abs(run.pose[:, :, 1]).max() < 0.005, "lateral drift"


def test_robots_never_collide(runs):
    gaps = np.array([min_gaps(run) for run in runs])
    assert gaps.min() > robot_diameter + 0.3, gaps.min()


def test_same_seed_gives_identical_runs_whatever_the_batch(config):
    alone = simulate(config.replace(sim={"duration": 10.0}), [5])[0]
    batched = simulate(config.replace(sim={"duration": 10.0}), [4, 5, 6], threads=2)[1]
    for name in ("v", "yaw_rate", "v_ref", "v_des", "pose"):
        assert np.array_equal(getattr(alone, name), getattr(batched, name)), name
    assert alone.meta == batched.meta


def test_different_seeds_give_different_references(runs):
    assert not np.array_equal(runs[0].v_ref, runs[1].v_ref)


def test_followers_receive_the_predecessors_measured_speed(runs):
    run = runs[0]
    assert np.array_equal(run.v_des[0], run.v_ref)
    assert np.array_equal(run.v_des[1:], run.v[:-1])
