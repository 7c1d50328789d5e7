"""The fault zoo's signatures: each message attack falsifies what its link sends as documented (read off the
messages the channel carried), the torque loss turns its robot, an encoder's lost counts make its robot run
faster than it measures, and the zoo leaves the configurations of runs
without it as they were."""

from __future__ import annotations

import numpy as np
import pytest

from qbot_lab.errors import ConfigError
from qbot_lab.sim.experiment import Experiment, simulate

DURATION = 20.0
SEED = 5


def sent_and_measured(config, name: str, settings: dict | None = None):
    """One run of ``name``: its fault parameters, each link's sent payloads (links, K) and the senders' measured
    speeds (links, K)."""
    fault = {"name": name, **({name: settings} if settings else {})}
    experiment = Experiment(config.replace(sim={"duration": DURATION}, fault=fault))
    experiment.reset([SEED])
    while not experiment.done:
        experiment.step()
    (run,) = experiment.records()
    return run.meta["fault"], experiment.channel.payload[0].copy(), run.v[:-1], run


def test_bias_adds_a_constant_on_one_link(config):
    fault, sent, measured, _ = sent_and_measured(config, "bias")
    link = fault["link"] - 1
    np.testing.assert_allclose(sent[link] - measured[link], fault["offset"], atol=1e-12)
    np.testing.assert_array_equal(sent[1 - link], measured[1 - link])
    assert 0.03 <= abs(fault["offset"]) <= 0.08


def test_scaling_multiplies_the_senders_speed(config):
    fault, sent, measured, _ = sent_and_measured(config, "scaling")
    link = fault["link"] - 1
    np.testing.assert_allclose(sent[link], fault["factor"] * measured[link], atol=1e-12)
    assert 0.5 <= fault["factor"] <= 0.8


def test_stale_freezes_the_value_of_its_onset(config):
    fault, sent, measured, run = sent_and_measured(config, "stale", {"start": [8.0, 12.0]})
    link, k0 = fault["link"] - 1, int(np.searchsorted(run.t, fault["onset"] - 1e-9))
    np.testing.assert_array_equal(sent[link, :k0], measured[link, :k0])
    assert np.all(sent[link, k0:] == measured[link, k0]) and np.ptp(measured[link, k0:]) > 0.01


def test_stop_reports_zero_from_its_onset(config):
    fault, sent, measured, run = sent_and_measured(config, "stop", {"start": [8.0, 12.0]})
    link, k0 = fault["link"] - 1, int(np.searchsorted(run.t, fault["onset"] - 1e-9))
    np.testing.assert_array_equal(sent[link, :k0], measured[link, :k0])
    assert np.all(sent[link, k0:] == 0.0) and np.abs(measured[link, k0:]).max() > 0.01


def test_random_speed_ignores_the_sender(config):
    fault, sent, measured, _ = sent_and_measured(config, "random_speed")
    link = fault["link"] - 1
    assert sent[link].min() >= 0.0 and sent[link].max() <= 0.7 and np.std(sent[link]) > 0.15
    assert abs(np.corrcoef(sent[link], measured[link])[0, 1]) < 0.3


def test_replay_plays_back_a_recorded_stretch(config):
    fault, sent, measured, run = sent_and_measured(config, "replay", {"start": [12.0, 14.0], "length": [3.0, 4.0]})
    link, k0 = fault["link"] - 1, int(np.searchsorted(run.t, fault["onset"] - 1e-9))
    first, last = (int(round(t / config.sim.sample_time)) for t in fault["recorded"])
    stretch = measured[link, first:last]
    assert last <= k0 and 30 <= len(stretch) <= 40
    played = sent[link, k0:]
    np.testing.assert_array_equal(played, np.resize(stretch, played.shape))
    np.testing.assert_array_equal(sent[link, :k0], measured[link, :k0])


def test_torque_loss_turns_its_robot_and_leaves_the_messages(config):
    fault, sent, measured, run = sent_and_measured(config, "torque", {"robots": [3], "loss": [0.5, 0.5]})
    _, _, _, healthy = sent_and_measured(config, "none")
    np.testing.assert_array_equal(sent, measured)
    assert fault["robot"] == 3 and fault["loss"] == 0.5
    turning, calm = np.abs(run.yaw_rate[2]).max(), np.abs(healthy.yaw_rate[2]).max()
    assert turning > 5 * calm, f"the weakened wheel turns qbot3: {turning:.3f} against {calm:.3f} rad/s healthy"
    assert np.abs(run.yaw_rate[:2]).max() < 2 * np.abs(healthy.yaw_rate[:2]).max() + 1e-3


def true_speed(run, robot: int) -> np.ndarray:
    """The robot's (0-based) forward speed from its true poses, m/s (K - 1)."""
    step = np.diff(run.pose[robot, :, :2], axis=0) / np.diff(run.t)[:, None]
    heading = run.pose[robot, 1:, 2]
    return step[:, 0] * np.cos(heading) + step[:, 1] * np.sin(heading)


def test_an_encoder_losing_counts_hides_a_faster_turning_robot(config):
    fault, sent, measured, run = sent_and_measured(config, "encoder", {"robots": [3], "loss": [0.2, 0.2]})
    _, _, _, healthy = sent_and_measured(config, "none")
    np.testing.assert_array_equal(sent, measured)
    np.testing.assert_array_equal(run.v[:2], healthy.v[:2])  # the robots ahead are untouched
    travelled = [np.abs(true_speed(r, 2)).sum() / np.abs(r.v[2, 1:]).sum() for r in (run, healthy)]
    # the loop drives the miscounted wheel 1 / 0.8 as fast: the robot goes (1 + 1.25) / 2 as far as it measures
    assert abs(travelled[0] - 1.125) < 0.02 and abs(travelled[1] - 1.0) < 0.02, travelled
    turning, calm = np.abs(run.gyro[2]).max(), np.abs(healthy.gyro[2]).max()
    assert turning > 5 * calm, f"the fast wheel turns qbot3: {turning:.3f} against {calm:.3f} rad/s healthy"
    assert fault["wheel"] in ("left", "right") and fault["loss"] == 0.2


def test_an_onset_holds_an_attack_back(config):
    fault, sent, measured, run = sent_and_measured(config.replace(fault={"onset": 9.0}), "bias")
    link, k0 = fault["link"] - 1, int(np.searchsorted(run.t, 9.0 - 1e-9))
    assert fault["onset"] == 9.0
    np.testing.assert_array_equal(sent[link, :k0], measured[link, :k0])
    np.testing.assert_allclose(sent[link, k0:] - measured[link, k0:], fault["offset"], atol=1e-12)


def test_the_zoo_leaves_other_configurations_as_they_were(config):
    (run,) = simulate(config.replace(sim={"duration": 2.0}), [1])
    tables = set(run.meta["config"]["fault"])
    assert tables == {"name", "frequency", "motor", "fdi", "delay", "dos", "switching"}
    changed = config.replace(fault={"bias": {"offset": [0.1, 0.1]}})
    assert to_fault_mapping(changed)["bias"] == {"offset": [0.1, 0.1], "links": [1, 2]}


def to_fault_mapping(config) -> dict:
    from qbot_lab.config import to_mapping

    return to_mapping(config)["fault"]


@pytest.mark.parametrize("fault, match", [
    ({"name": "replay", "replay": {"start": [4.0, 6.0], "length": [5.0, 8.0]}}, "fault.replay.start"),
    ({"name": "torque", "torque": {"loss": [0.5, 1.0]}}, "fault.torque.loss"),
    ({"name": "stale", "stale": {"start": [10.0, 60.0]}}, "fault.stale.start"),
    ({"name": "bias", "bias": {"links": [3]}}, "fault.bias.links"),
    ({"name": "torque", "torque": {"robots": [4]}}, "fault.torque.robots"),
    ({"name": "encoder", "encoder": {"loss": [0.5, 1.0]}}, "fault.encoder.loss"),
    ({"name": "encoder", "encoder": {"robots": [0]}}, "fault.encoder.robots"),
    ({"name": "scaling", "scaling": {"factor": [float("nan"), 1.0]}}, "fault.scaling.factor"),
])
def test_bad_zoo_settings_are_refused(config, fault, match):
    with pytest.raises(ConfigError, match=match):
        config.replace(fault=fault)
