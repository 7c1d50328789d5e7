"""The fault zoo on the CAV platoon: each attack's signature in the messages and speeds, the configurations of
runs written before unchanged, bad settings refused, and ``qbot-lab open-set`` scoring a CAV model."""

from __future__ import annotations

import json

import numpy as np
import pytest

from qbot_lab.cav.config import CAVConfig
from qbot_lab.cav.simulate import simulate
from qbot_lab.cli import main
from qbot_lab.config import to_mapping
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import InlineExecutor
from qbot_lab.diagnosis.training.config import TrainingConfig
from qbot_lab.diagnosis.training.dagger import train
from qbot_lab.errors import ConfigError
from qbot_lab.runs import fault_member

CONFIG = CAVConfig().replace(sim={"duration": 40.0})
SEEDS = [3, 4]


@pytest.fixture(scope="module")
def healthy():
    return simulate(CONFIG, SEEDS)


def _link(run):
    """The receiver k of the attacked link, the sample its attack starts at, and the message minus the sender's
    speed."""
    k = fault_member(run.meta["fault"])
    start = int(round(run.meta["fault"]["start"] / CONFIG.sim.sample_time))
    return k, start, run.v_des[k - 1] - run.v[k - 2]


@pytest.mark.parametrize("name", ["bias", "scaling", "stale", "random_speed", "stop", "replay"])
def test_each_message_attack_writes_its_law_into_one_link(name, healthy):
    for run, base in zip(simulate(CONFIG.replace(fault={"name": name}), SEEDS), healthy):
        fault, (k, start, error) = run.meta["fault"], _link(run)
        sent = run.v[k - 2]
        assert np.array_equal(run.v[: k - 1], base.v[: k - 1])  # upstream of the link: untouched
        assert np.array_equal(run.v[:, :start], base.v[:, :start])  # and everything before the attack
        assert np.abs(run.v[k - 1] - base.v[k - 1]).max() > 0.1  # the receiver follows the forged speed
        assert np.array_equal(run.msg_seq, base.msg_seq)  # fresh sequence numbers: no message is late
        after = run.v_des[k - 1, start:]
        if name == "bias":
            assert 2.0 <= abs(fault["offset"]) <= 5.0 and np.allclose(error, fault["offset"], atol=1e-9)
        elif name == "scaling":
            assert np.allclose(run.v_des[k - 1], fault["factor"] * sent, atol=1e-9)
        elif name == "stale":
            assert 10.0 <= fault["onset"] <= 30.0 and np.all(after == sent[start])
        elif name == "random_speed":
            assert np.all(np.abs(run.v_des[k - 1]) <= 30.0) and np.unique(run.v_des[k - 1]).size == run.samples
            assert abs(np.corrcoef(run.v_des[k - 1], sent)[0, 1]) < 0.3  # whatever the sender's
        elif name == "stop":
            assert np.all(after == 0.0) and np.allclose(error[:start], 0.0, atol=1e-12)
        else:
            recorded, end = (int(round(x / CONFIG.sim.sample_time)) for x in fault["recorded"])
            assert fault["start"] >= fault["recorded"][1] and 5.0 <= fault["recorded"][1] - fault["recorded"][0] <= 10.0
            looped = sent[recorded + np.arange(after.size) % (end - recorded)]
            assert np.allclose(after, looped, atol=1e-9)  # the recorded stretch, over and over
        if name in ("stale", "stop", "replay"):
            assert fault["onset"] == fault["start"] and np.allclose(error[:start], 0.0, atol=1e-12)


def test_a_torque_loss_weakens_one_motor_without_noise(healthy):
    runs = simulate(CONFIG.replace(fault={"name": "torque"}), SEEDS)
    motor = simulate(CONFIG.replace(fault={"name": "motor"}), SEEDS)
    for run, base, noisy in zip(runs, healthy, motor):
        k, loss = fault_member(run.meta["fault"]), run.meta["fault"]["loss"]
        assert k == 2 and 0.3 <= loss <= 0.6 and np.array_equal(run.v[0], base.v[0])
        assert np.array_equal(run.v_des, np.vstack([base.v_ref, run.v[:-1]]))  # no message is touched
        # a gain drop: the speed error against the healthy run is smoother than the motor fault's noise makes it
        rough = [np.abs(np.diff(r.v[1] - base.v[1], 2)).mean() for r in (run, noisy)]
        assert np.abs(run.v[1] - base.v[1]).max() > 0.1 and rough[0] < rough[1], rough


def test_the_zoo_tables_leave_the_configurations_written_before_as_they_were():
    zoo = {"bias", "scaling", "stale", "random_speed", "stop", "replay", "torque"}
    assert not zoo & set(to_mapping(CONFIG)["fault"])
    changed = CONFIG.replace(fault={"name": "bias", "bias": {"offset": [1.0, 2.0]}})
    assert to_mapping(changed)["fault"]["bias"] == {"offset": [1.0, 2.0]}
    assert CAVConfig().replace(**to_mapping(changed)) == changed


@pytest.mark.parametrize("fault, message", [
    ({"name": "stop", "stop": {"start": [10.0, 45.0]}}, "fault.stop.start reaches 45.0 s"),
    ({"name": "stale", "onset": 15.0}, "fault.stale.start reaches 45.0 s"),
    ({"name": "replay", "replay": {"start": [8.0, 20.0]}}, "fault.replay.start"),
    ({"name": "torque", "torque": {"loss": [0.5, 1.0]}}, "fault.torque.loss must stay below 1"),
    ({"name": "scaling", "scaling": {"factor": [0.8, 0.5]}}, "reversed"),
    ({"name": "random_speed", "random_speed": {"speed": [0.0, float("nan")]}}, "finite"),
    ({"name": "bias", "bias": {"size": [1.0, 2.0]}}, "unknown configuration key fault.bias.'size'"),
])
def test_bad_zoo_settings_are_refused(fault, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(".", r"\.")):
        CONFIG.replace(fault=fault)


@pytest.mark.slow
def test_open_set_scores_a_cav_model_against_the_platoon_zoo(tmp_path, capsys):
    config = CAVConfig().replace(sim={"duration": 35.0})  # the detectors' causal parts reach 20 s back
    generate(tmp_path / "d0", DatasetSpec(config, per_class=6, seed=5), InlineExecutor())
    train(list(Dataset(tmp_path / "d0")), config, tmp_path / "model",
          TrainingConfig(history=40, hidden=(16, 16), d0_epochs=1, dagger_epochs=1, rollouts=3, retrain_epochs=1,
                         validation_per_class=1, stride=5, linear=True))
    out = tmp_path / "open"
    argv = ["open-set", "--model", str(tmp_path / "model"), "--zoo", "random_speed,torque", "--per-class", "3",
            "--calibration-per-class", "4", "--alpha", "0.2", "--workers", "1", "--out", str(out)]
    assert main(argv) == 0
    result = json.loads((out / "open_set.json").read_text())
    assert result["tier"] == {"lab_scale": 0.0} and set(result["rows"]) == {"training"}
    for block in result["rows"]["training"].values():
        assert block["known"]["runs"] == 9 and set(block["zoo"]) == {"random_speed", "torque"}
    zoo = list(Dataset(out / "data" / "zoo"))
    assert {run.meta["platform"] for run in zoo} == {"cav"} and len(zoo) == 6
    capsys.readouterr()
    for extra, message in ((["--zoo", "encoder"], "unknown zoo class 'encoder'"),
                           (["--lab-scale", "1"], "the cav platform has one tier")):
        assert main([*argv[:-1], str(tmp_path / "bad"), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0] and not (tmp_path / "bad").exists()
