"""Healthy or faulty, and since when: fault onsets, the detection statistic, its calibration to a false-alarm rate,
and the detection measures of ``qbot-lab evaluate``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from qbot_lab.cli import main
from qbot_lab.diagnosis.detection import Detector, calibrate, calibrate_unlabelled, first_alarm, held
from qbot_lab.errors import ConfigError, QbotLabError
from qbot_lab.sim.experiment import simulate

SHORT = {"duration": 20.0}


@pytest.mark.parametrize("name", ["motor", "fdi", "delay", "dos"])
def test_a_fault_changes_nothing_before_its_onset(config, name):
    base = config.replace(sim=SHORT)
    (healthy,) = simulate(base, [3])
    (run,) = simulate(base.replace(fault={"name": name, "onset": [8.0, 12.0]}), [3])
    onset = run.meta["fault"]["onset"]
    assert 8.0 <= onset <= 12.0
    before = int(onset / 0.1) - 1
    assert np.array_equal(run.v[:, :before], healthy.v[:, :before])
    assert not np.allclose(run.v[:, before + 30:], healthy.v[:, before + 30:])


def test_runs_faulty_from_the_start_read_as_before_onsets_existed(config):
    assert "onset" not in config.replace(fault={"name": "fdi"}).fault.to_mapping()
    fixed = config.replace(sim=SHORT, fault={"name": "fdi", "onset": 5.0})
    assert fixed.fault.onset == (5.0, 5.0) and fixed.fault.to_mapping()["onset"] == [5.0, 5.0]
    (run,) = simulate(fixed, [1])
    assert run.meta["fault"]["onset"] == 5.0


@pytest.mark.parametrize("onset, message", [(-1.0, "above 0"), (float("nan"), "finite"), (20.0, "before the run"),
                                            ([5.0, 3.0], "reversed"), ("soon", "number of seconds")])
def test_bad_onsets_are_refused(config, onset, message):
    with pytest.raises(ConfigError, match=message):
        config.replace(sim=SHORT, fault={"name": "motor", "onset": onset})


def test_an_onset_at_the_run_end_is_one_line_and_exit_2(tmp_path, capsys):
    toml = tmp_path / "late.toml"
    toml.write_text("[sim]\nduration = 10.0\n[fault]\nonset = 12.0\n")
    out = tmp_path / "run.npz"
    assert main(["simulate", "--fault", "motor", "--config", str(toml), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fault.onset" in err[0] and not out.exists()


def test_the_alarm_waits_for_the_held_statistic():
    values = np.array([np.nan, 1.0, 5.0, 5.0, 1.0, 5.0, 5.0, 5.0, 1.0])
    assert held(values, 3).tolist()[5:8] == [1.0, 1.0, 5.0]
    detector = Detector(threshold=4.0, hold=3, rate=0.1, runs=10, run_s=50.0, largest=3.0, location=1.0, scale=0.1)
    assert first_alarm(values, detector) == 7
    assert detector.alarm(np.ones(9)) is None


def test_calibration_sits_above_every_healthy_maximum_and_refuses_bad_settings():
    rng = np.random.default_rng(0)
    healthy = [1.0 + 0.1 * rng.standard_normal(501) for _ in range(50)]
    detector = calibrate(healthy, 0.1, rate=0.1, hold=5)
    assert detector.threshold >= detector.largest == max(np.max(held(s, 5)) for s in healthy)
    assert all(first_alarm(s, detector) is None for s in healthy)
    stricter = calibrate(healthy, 0.1, rate=0.01, hold=5)
    assert stricter.threshold >= detector.threshold
    for rate in (0.0, 1.0, float("nan"), -0.5):
        with pytest.raises(QbotLabError, match="false-alarm rate"):
            calibrate(healthy, 0.1, rate=rate)
    with pytest.raises(QbotLabError, match="at least 10"):
        calibrate(healthy[:5], 0.1)


def test_unlabelled_runs_calibrate_on_every_robot_but_the_located_one():
    rng = np.random.default_rng(1)

    def runs(level, count=60, faulty=True, robots=(1.0, 1.0)):
        """Per-robot statistics of two watched robots at their own levels; two runs in three with a fault at
        one of them (eight times its level)."""
        out = []
        for i in range(count):
            values = level * np.array(robots)[:, None] * (1.0 + 0.1 * rng.standard_normal((2, 501)))
            if faulty and i % 3:
                values[i % 2] *= 8.0
            out.append(values)
        return out

    design, lab = runs(1.0), runs(10.0)
    adapted = calibrate_unlabelled(lab, 0.1, rate=0.1, hold=5)
    assert adapted.runs == 60 and adapted.threshold >= adapted.largest
    assert adapted.threshold < 8.0 * 10 * 0.7  # the faults' robots were set aside
    assert 8.0 < adapted.threshold / calibrate_unlabelled(design, 0.1).threshold < 12.0  # it follows the tier
    # robots at levels of their own, all healthy: the higher robot is counted too, and fresh runs raise no alarm
    uneven = calibrate_unlabelled(runs(1.0, 100, faulty=False, robots=(1.6, 1.0)), 0.1)
    fresh = runs(1.0, 100, faulty=False, robots=(1.6, 1.0))
    assert uneven.threshold > max(np.max(held(v[0], 5)) for v in fresh[:50])
    assert sum(uneven.alarm(uneven.watch(v)) is not None for v in fresh) <= 1
    # each robot alarms at its own threshold: the lower robot's, scaled up to the higher's by its weight
    assert uneven.weights[0] == 1.0 and 1.3 < uneven.weights[1] < 2.0
    quiet = fresh[0].copy()
    quiet[1] *= 1.8  # a fault on the lower robot, under the higher robot's threshold
    assert first_alarm(quiet.max(axis=0), uneven) is None and uneven.alarm(uneven.watch(quiet)) is not None
    assert Detector.from_json(uneven.to_json()) == uneven
    saved = {key: value for key, value in uneven.to_json().items() if key != "weights"}  # an older model's
    assert Detector.from_json(saved).weights is None
    with pytest.raises(QbotLabError, match="watches 2 robots"):
        uneven.watch(quiet[:1])
    with pytest.raises(QbotLabError, match="at least 2 watched robots"):
        calibrate_unlabelled([v[:1] for v in lab], 0.1)
    with pytest.raises(QbotLabError, match="at least 10"):
        calibrate_unlabelled(lab[:5], 0.1)


@pytest.mark.slow
def test_detect_and_evaluate_report_false_alarms_and_delays(tmp_path, capsys):
    from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
    from qbot_lab.diagnosis.training.config import TrainingConfig
    from qbot_lab.diagnosis.training.dagger import train
    from qbot_lab.sim.config import ExperimentConfig

    config = ExperimentConfig()  # D0 may hold healthy runs beside the faults: training takes them
    generate(tmp_path / "d0", DatasetSpec(config, classes=("none", "motor", "fdi", "delay"), per_class=8, seed=20))
    tiny = TrainingConfig(history=40, hidden=(32, 32), d0_epochs=2, dagger_epochs=1, rollouts=3, retrain_epochs=1,
                          validation_per_class=1, stride=4)
    model = train(list(Dataset(tmp_path / "d0")), config, tmp_path / "model", tiny)
    assert model.classes_ == ["motor", "fdi", "delay"] and model.log["d0_runs"] == 32
    assert model.using("training").detectors == {}  # none calibrated yet: no alarms, as the model decides alone
    with pytest.raises(QbotLabError, match="detect --adapt"):
        model.using("adapted")
    healthy, faults = tmp_path / "healthy", tmp_path / "faults"
    generate(healthy, DatasetSpec(config, classes=("none",), per_class=12, seed=31))
    generate(faults, DatasetSpec(config.replace(fault={"onset": [10.0, 30.0]}), per_class=3, seed=32))
    recorded = tmp_path / "recorded"  # runs of the robots, faulty or not, for --adapt
    generate(recorded, DatasetSpec(config, classes=("none", "motor", "fdi", "delay"), per_class=8, seed=33))
    folder = str(tmp_path / "model")
    # healthy runs need a detector; bad settings write nothing
    assert main(["evaluate", "--model", folder, "--data", str(healthy)]) == 2
    assert "qbot-lab detect" in capsys.readouterr().err
    assert main(["detect", "--model", folder, "--rate", "1.5"]) == 2
    assert main(["detect", "--model", folder, "--runs", "12", "--commission", str(faults)]) == 2
    assert not (tmp_path / "model" / "detection.json").exists()
    assert main(["detect", "--model", folder, "--runs", "12", "--commission", str(healthy)]) == 2  # 12 > 10
    assert main(["detect", "--model", folder, "--runs", "12", "--adapt", str(faults)]) == 2  # 9 < 10
    assert not (tmp_path / "model" / "detection.json").exists()
    capsys.readouterr()
    assert main(["detect", "--model", folder, "--runs", "12", "--adapt", str(recorded)]) == 0
    saved = json.loads((tmp_path / "model" / "detection.json").read_text())
    assert set(saved["methods"]) == set(saved["adapted"]) == {"transmissibility_extended", "novice_d0", "dagger"}
    assert saved["calibration"]["adapt"] == str(recorded)
    assert all(len(d["weights"]) == 2 for d in saved["adapted"].values())  # each robot at its own threshold
    assert capsys.readouterr().out.count("(per robot: ") == 3
    out = tmp_path / "eval.json"
    roc = tmp_path / "roc.png"
    assert main(["evaluate", "--model", folder, "--data", str(healthy), str(faults), "--out", str(out),
                 "--roc", str(roc)]) == 0
    assert "false alarms" in capsys.readouterr().out and roc.read_bytes()[:4] == b"\x89PNG"
    evaluated = json.loads(out.read_text())
    assert set(evaluated["detection_adapted"]) == set(saved["adapted"])
    block = evaluated["detection"]["dagger"]
    assert block["healthy_runs"] == 12 and block["fault_runs"] == 9 and 0 <= block["false_alarms"] <= 12
    assert block["four_class"]["classes"] == ["none", "motor", "fdi", "delay"]
    assert all(0.0 <= block["roc"][c]["auc"] <= 1.0 for c in ("motor", "fdi", "delay"))
    if block["detected"]:
        assert block["delay_s"]["median"] > -10.0  # from the onset (an alarm before it is a false one)
    diagnosis = model.__class__  # the same answers through the Python surface
    loaded = __import__("qbot_lab").load_model(tmp_path / "model")
    assert isinstance(loaded, diagnosis) and set(loaded.detectors) == set(saved["methods"])
    verdict = loaded.diagnose(list(Dataset(faults))[0])
    assert verdict["class"] in ("healthy", *loaded.classes_)
    # the adapted thresholds raise the alarms where asked; the model itself keeps the training tier's
    lab = loaded.using("adapted")
    assert lab.detectors == loaded.adapted != loaded.detectors and lab.commissioned == loaded.commissioned
    training = {key: Detector.from_json(value) for key, value in saved["methods"].items()}
    assert lab.streamer()().detector == loaded.adapted["dagger"] and loaded.detectors == training
    for bad, message in (("commissioned", "no commissioned detectors"), ("lab", "unknown detector set")):
        with pytest.raises(QbotLabError, match=message):
            loaded.using(bad)
    decisions = tmp_path / "decisions.json"
    capsys.readouterr()
    assert main(["classify", "--model", folder, "--data", str(faults), "--detectors", "commissioned",
                 "--out", str(decisions)]) == 2
    assert "detect --commission" in capsys.readouterr().err and not decisions.exists()
    assert main(["classify", "--model", folder, "--data", str(faults), "--detectors", "adapted",
                 "--out", str(decisions)]) == 0
    rows = json.loads(decisions.read_text())
    assert rows["detectors"] == "adapted"
    adapted_alarms = [lab.diagnose(run)["alarm_s"] for run in Dataset(faults)]
    assert [row["alarm_s"] for row in rows["runs"]] == adapted_alarms


@pytest.mark.slow
def test_the_online_alarm_comes_at_the_sample_the_whole_run_gives(tmp_path, config):
    from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
    from qbot_lab.diagnosis.detection import statistic
    from qbot_lab.diagnosis.novice.online import OnlineClassifier
    from qbot_lab.diagnosis.training.config import TrainingConfig
    from qbot_lab.diagnosis.training.dagger import train

    generate(tmp_path / "d0", DatasetSpec(config, per_class=8, seed=40))
    tiny = TrainingConfig(history=40, hidden=(32, 32), d0_epochs=2, dagger_epochs=0, validation_per_class=1, stride=4)
    novice = train(list(Dataset(tmp_path / "d0")), config, tmp_path / "model", tiny)["dagger"]
    (run,) = simulate(config.replace(sim={"duration": 40.0}, fault={"name": "fdi", "onset": 15.0}), [9])
    values = statistic(novice, run)
    # a threshold the run crosses for a while (a tiny model's calibrated one may never be), robot 3 at a lower
    # threshold of its own (weights): the two must agree
    detector = Detector(float(np.nanpercentile(values, 80)), 5, 0.1, 10, 40.0, 1.0, 1.0, 0.1, weights=(1.0, 1.5))
    expected = detector.alarm(statistic(novice, run, detector))
    online = OnlineClassifier(novice, run.robots, detector=detector)
    flags = [online.step(run.v[:, k], run.yaw_rate[:, k], seq=run.msg_seq[:, k]).detected for k in range(run.samples)]
    first = flags.index(True) if True in flags else None
    assert expected is not None and first == expected and all(flags[first:])  # held once raised
    assert online.alarms[0] == (-1 if expected is None else expected)
