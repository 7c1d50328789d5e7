"""Each fault does what it should, asserted from the recorded signals (paper Sections 8.1-8.3)."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.data.metrics import min_gaps, robot_diameter, tracking_lag
from qbot_lab.sim.experiment import simulate
from qbot_lab.sim.faults import fault_names

SEEDS = list(range(12))
HEALTHY_LAG = 0.2  # s: a healthy follower's speed trails its predecessor's by two samples


@pytest.fixture(scope="module")
def runs(config):
    return {name: simulate(config.replace(fault={"name": name}), SEEDS) for name in ("none", "motor", "fdi", "delay")}


def test_the_papers_classes_are_registered():
    assert {"none", "motor", "fdi", "delay"} <= set(fault_names())


def test_fdi_moves_the_receiver_and_leaves_the_sender_alone(runs):
    for healthy, faulty in zip(runs["none"], runs["fdi"]):
        link = faulty.meta["fault"]["link"]
        sender, receiver = link - 1, link
        assert np.array_equal(faulty.v[: sender + 1], healthy.v[: sender + 1]), "the sender is unaffected"
        shift = int(round(HEALTHY_LAG / 0.1))
        deviation = faulty.v[receiver, shift:] - faulty.v[sender, :-shift]
        healthy_deviation = healthy.v[receiver, shift:] - healthy.v[sender, :-shift]
        assert np.sqrt(np.mean(deviation**2)) > 2 * np.sqrt(np.mean(healthy_deviation**2))
        assert np.abs(faulty.v_des[receiver] - faulty.v[sender]).max() == pytest.approx(
            faulty.meta["fault"]["amplitude"], abs=1e-12), "the receiver is told its predecessor's speed + FDI"


def test_delay_shows_as_a_lag_of_the_drawn_delay(runs):
    for run in runs["delay"]:
        link, delay = run.meta["fault"]["link"], run.meta["fault"]["delay"]
        lag = tracking_lag(run, max_lag=4.0)[link]
        assert abs(lag - HEALTHY_LAG - delay) <= 0.2, (lag, delay)
        others = np.delete(tracking_lag(run, max_lag=4.0), link)
        assert np.allclose(others, HEALTHY_LAG), "only the delayed link lags"


def test_motor_fault_turns_the_faulty_robot_only(runs):
    for run in runs["motor"]:
        robot = run.meta["fault"]["robot"] - 1
        yaw = np.abs(run.yaw_rate).max(axis=1)
        expected = run.meta["fault"]["amplitude"] / 0.235  # rad/s at the noise's peak
        assert yaw[robot] == pytest.approx(expected, rel=0.15)
        assert np.all(np.delete(yaw, robot) < 0.02), yaw
        heading = np.abs(np.unwrap(run.pose[robot, :, 2])).max()
        assert np.degrees(heading) > 10, "2-D motion, as on the real robot"


def test_no_fault_shows_none(runs):
    for run in runs["none"]:
        assert np.abs(run.yaw_rate).max() < 0.02
        assert np.allclose(tracking_lag(run, max_lag=4.0), HEALTHY_LAG)
        assert run.meta["fault"] == {"name": "none"}


def test_every_drawn_value_is_in_the_metadata(runs, config):
    for run in runs["motor"]:
        fault = run.meta["fault"]
        assert fault["location"] in ("qbot2", "qbot3") and fault["wheel"] == "right"
        assert 0.02 <= fault["frequency"] <= 1.0 and fault["amplitude"] == 0.05
    for name in ("fdi", "delay"):
        locations = {run.meta["fault"]["location"] for run in runs[name]}
        assert locations == {"qbot1->qbot2", "qbot2->qbot3"}, "both links are drawn"
    assert all(1.0 <= run.meta["fault"]["delay"] <= 3.0 for run in runs["delay"])
    assert all(0.02 <= run.meta["fault"]["frequency"] <= 1.0 for run in runs["fdi"])
    tolerances = runs["none"][0].meta["tolerances"]
    assert np.shape(tolerances["motor_constant"]) == (3, 2)


def test_faults_do_not_make_robots_collide(runs):
    for name, group in runs.items():
        assert min(min_gaps(run).min() for run in group) > robot_diameter, name


def test_time_varying_delay_wanders_over_its_range(config):
    cfg = config.replace(fault={"name": "delay", "delay": {"mode": "varying"}, "frequency": [0.2, 0.3]})
    run = simulate(cfg, [3])[0]
    link = run.meta["fault"]["link"]
    held = run.msg_seq[link - 1]
    age = run.t - held * 0.1  # s since the held message was sent
    settled = run.t > 3.5
    assert age[settled].min() >= 1.0 - 1e-9 and age[settled].max() <= 3.0 + 0.1 + 1e-9
    assert age[settled].max() - age[settled].min() > 1.0, "the delay varies"
    assert np.all(np.diff(held) >= 0), "never a message older than the one held"
