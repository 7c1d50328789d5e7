"""Faults nobody trained for: the conformal unknown answer holds its rate on runs like its calibration runs, and
``qbot-lab open-set`` scores a model against zoo classes, refusing bad settings with one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from qbot_lab.cli import main
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import InlineExecutor
from qbot_lab.diagnosis.models import load_model
from qbot_lab.diagnosis.novice.online import OnlineClassifier, calibrate_online_rejector, online_patterns
from qbot_lab.diagnosis.open_set import UNKNOWN, Rejector, check_alpha, fit_rejector, patterns
from qbot_lab.diagnosis.training.config import TrainingConfig
from qbot_lab.diagnosis.training.dagger import train
from qbot_lab.errors import QbotLabError
from qbot_lab.sim.config import ExperimentConfig

TINY = TrainingConfig(history=40, hidden=(16, 16), d0_epochs=1, dagger_epochs=1, rollouts=3, retrain_epochs=1,
                      validation_per_class=1, stride=5)


def test_the_rejection_holds_its_rate_and_rejects_other_patterns():
    rng = np.random.default_rng(7)
    centres = {"motor": np.array([0.0, 2.0, 1.0]), "fdi": np.array([2.0, 0.0, 1.0])}
    decided = ["motor", "fdi"] * 300
    patterns = np.array([centres[d] + rng.normal(0, 0.3, 3) for d in decided])
    rejector = fit_rejector(decided, patterns, alpha=0.05)
    for label, centre in centres.items():
        fresh = centre + rng.normal(0, 0.3, (4000, 3))
        rejected = np.mean([a == UNKNOWN for a in rejector.answers([label] * 4000, fresh)])
        assert 0.03 <= rejected <= 0.05 + 3 * np.sqrt(0.05 * 0.95 / 4000), f"{label}: {rejected:.3f} at alpha 0.05"
    # decided motor, but a pattern of its own: neither the motor runs' nor the fdi runs'
    other = np.array([0.0, 2.0, 2.5]) + rng.normal(0, 0.3, (1000, 3))
    assert np.mean([a == UNKNOWN for a in rejector.answers(["motor"] * 1000, other)]) > 0.9
    # each class is judged by its own runs: the fdi pattern is far out for motor
    assert rejector.answers(["motor", "fdi"], np.array([centres["fdi"]] * 2)) == [UNKNOWN, "fdi"]
    assert rejector.answers(["delay"], np.array([centres["motor"]])) == [UNKNOWN]  # no run was decided as it
    assert Rejector.from_json(json.loads(json.dumps(rejector.to_json()))) == rejector
    probabilities = fit_rejector(["a", "b"] * 50, rng.dirichlet([5, 1], 100), alpha=0.1, gaussian=False)
    assert probabilities.answers(["a"], np.array([[0.34, 0.33]])) == [UNKNOWN]


@pytest.mark.parametrize("alpha", [0.0, 1.0, -0.1, float("nan"), True, "0.1"])
def test_bad_alphas_are_refused(alpha):
    with pytest.raises(QbotLabError, match="alpha"):
        check_alpha(alpha)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("open_set")
    config = ExperimentConfig().replace(sim={"duration": 20.0})
    generate(root / "d0", DatasetSpec(config, per_class=6, seed=5), InlineExecutor())
    train(list(Dataset(root / "d0")), config, root / "model", TINY)
    return root


def test_open_set_scores_every_method_against_the_zoo(trained, capsys):
    out = trained / "open"
    argv = ["open-set", "--model", str(trained / "model"), "--zoo", "random_speed,torque", "--per-class", "3",
            "--calibration-per-class", "4", "--alpha", "0.2", "--workers", "1", "--out", str(out)]
    assert main(argv) == 0
    result = json.loads((out / "open_set.json").read_text())
    assert (out / "open_set.png").stat().st_size > 0 and "answered unknown (AUROC)" in (out / "open_set.md").read_text()
    assert set(result["rows"]) == {"training"}
    assert set(result["rows"]["training"]) == {"transmissibility_extended", "novice_d0", "dagger"}
    for block in result["rows"]["training"].values():
        assert block["known"]["runs"] == 9 and 0.0 <= block["known"]["coverage"] <= 1.0
        for name in ("random_speed", "torque"):
            zoo = block["zoo"][name]
            assert zoo["runs"] == 3 and zoo["unknown"] + sum(zoo["named"].values()) == pytest.approx(1.0)
    # a random speed on a link fits no known class' relation: its best class norm exceeds every known run's
    expert = load_model(trained / "model")["transmissibility_extended"]
    zoo = [run for run in Dataset(out / "data" / "zoo") if run.label == "random_speed"]
    best = {name: patterns(expert, runs)[1][:, :3].min(axis=1) for name, runs in
            (("known", list(Dataset(out / "data" / "known"))), ("random_speed", zoo))}
    assert best["random_speed"].min() > best["known"].max(), best
    assert "unknown (AUROC)" in capsys.readouterr().out
    before = (out / "open_set.json").read_bytes()
    assert main(argv) == 0 and (out / "open_set.json").read_bytes() == before  # the runs are kept, same answer


def test_a_run_is_judged_from_its_first_alarm_on(trained):
    from qbot_lab.diagnosis.detection import Detector, since_alarm, statistic
    from qbot_lab.sim.experiment import simulate

    config = ExperimentConfig().replace(sim={"duration": 40.0}, fault={"name": "fdi", "onset": 25.0})
    run = simulate(config, [11])[0]
    model = load_model(trained / "model")
    for key in ("transmissibility_extended", "dagger"):
        method = model[key]
        values = statistic(method, run)
        healthy = np.nanmax(values[run.t < 24.0])  # an alarm above what the healthy stretch reaches
        detector = Detector(float(healthy) * 1.01, 1, 0.1, 10, 40.0, float(healthy), 1.0, 0.1)
        alarm = detector.alarm(values)
        assert alarm is not None and run.t[alarm] >= 25.0
        since = since_alarm(method, run, alarm)
        assert 0 < since <= alarm
        (whole,), (late,) = patterns(method, [run])[1], patterns(method, [run], detector)[1]
        classes = len(method.classes_)
        scores = method.run_scores(run, since) if key == "transmissibility_extended" else \
            method.run_scores(run, None, since)
        assert np.allclose(np.exp(late[:classes]), np.clip(scores, 1e-12, 1e6))
        # the healthy stretch before the onset no longer dilutes the faulty link's pattern
        assert np.exp(late[:classes]).min() > np.exp(whole[:classes]).min()
        never = Detector(np.inf, 1, 0.1, 10, 40.0, 1.0, 1.0, 0.1)  # no alarm: the whole run, as without one
        assert np.array_equal(patterns(method, [run], never)[1], patterns(method, [run])[1])


@pytest.mark.slow
def test_the_online_pattern_of_a_whole_run_is_its_per_run_pattern(trained):
    novice = load_model(trained / "model")["dagger"]
    runs = list(Dataset(trained / "d0"))
    decided, online = online_patterns(novice, runs, evidence=runs[0].samples - novice.params.window)
    per_run, offline = patterns(novice, runs)
    healthy = len(novice.detectors)  # every robot's relative healthy norm: the same means
    assert np.allclose(online[:, -healthy:], offline[:, -healthy:], atol=1e-5)
    # located where those means are largest; the per-run pattern locates on every sample, first windows included
    same = [novice.locate(run) == novice.detector_targets[int(np.argmax(row[-healthy:]))]
            for run, row in zip(runs, online)]
    assert sum(same) >= 0.75 * len(runs)
    assert np.allclose(online[same], offline[same], atol=1e-5)
    assert [d for d, s in zip(decided, same) if s] == [d for d, s in zip(per_run, same) if s]
    _, early = online_patterns(novice, runs, evidence=20)  # what a closed-loop driver judges: 2 s of evidence
    assert early.shape == online.shape and not np.allclose(early, online)
    # the online answer, run by run, is the rejector's on those patterns, judged once the evidence is in
    rejector = calibrate_online_rejector(novice, runs, evidence=20, alpha=0.2)
    answers = rejector.answers(*online_patterns(novice, runs, evidence=20))
    stream = OnlineClassifier(novice, 3, rejector=rejector, evidence=20)
    steps = [stream.step(runs[0].v[:, k], runs[0].yaw_rate[:, k], runs[0].gyro[:, k], runs[0].msg_seq[:, k])
             for k in range(runs[0].samples)]
    assert [s.unknown for s in steps[: novice.params.window + 19]] == [False] * (novice.params.window + 19)
    assert steps[-1].unknown == (answers[0] == UNKNOWN) and {s.unknown for s in steps[novice.params.window + 19:]} \
        == {answers[0] == UNKNOWN}
    with pytest.raises(QbotLabError, match="evidence"):
        OnlineClassifier(novice, 3, rejector=rejector)


@pytest.mark.parametrize("extra, message", [
    (["--alpha", "1.5"], "alpha must lie in (0, 1)"),
    (["--zoo", "gremlins"], "unknown zoo class 'gremlins'"),
    (["--zoo", "fdi"], "one of the model's classes"),
    (["--zoo", "stop"], "fault.stop.start"),  # the model's 20-s runs end before the stop's default start
    (["--alpha", "0.2", "--calibration-per-class", "3"], "too few for alpha 0.2"),
])
def test_bad_open_set_settings_are_one_line_and_exit_2(trained, tmp_path, capsys, extra, message):
    out = tmp_path / "open"
    assert main(["open-set", "--model", str(trained / "model"), "--per-class", "1", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and not out.exists()
