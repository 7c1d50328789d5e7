"""The decision on the whole residual pattern: a class no operator explains (a random speed on a link) is named
from its pattern, the explained classes keep the minimum-norm rule, and online equals offline."""

from __future__ import annotations

import json

import numpy as np
import pytest

from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import InlineExecutor
from qbot_lab.diagnosis.models import PATTERN_FILE, CheckpointError, load_model, write_pattern_decisions
from qbot_lab.diagnosis.novice.online import OnlineClassifier
from qbot_lab.diagnosis.pattern import PatternDecision, explained_classes, fit_pattern_decision
from qbot_lab.diagnosis.training.config import TrainingConfig
from qbot_lab.diagnosis.training.dagger import train
from qbot_lab.sim.config import ExperimentConfig

CLASSES = ("motor", "fdi", "random_speed")
TINY = TrainingConfig(history=40, hidden=(16, 16), d0_epochs=1, dagger_epochs=1, rollouts=3, retrain_epochs=1,
                      validation_per_class=5, stride=5, search_per_class=4)


def _synthetic(rng, runs_per_class=60):
    """Norms of two classes that their own hypotheses explain, and of one whose runs raise every norm tenfold
    without its own being the lowest (as a random speed does)."""
    scores, labels = [], []
    for label in CLASSES:
        for _ in range(runs_per_class):
            s = rng.lognormal(0.0, 0.1, 3)
            if label == "random_speed":
                s = 10 * s
            else:
                s[CLASSES.index(label)] *= 0.5
            scores.append(s)
            labels.append(label)
    healthy = rng.lognormal(0.0, 0.1, (len(labels), 2))
    return np.array(scores), healthy, labels


def test_an_unexplained_class_is_told_by_its_pattern_and_the_rule_decides_the_rest():
    rng = np.random.default_rng(3)
    scores, healthy, labels = _synthetic(rng)
    rule = [CLASSES[i] for i in np.argmin(scores, axis=1)]
    explained = explained_classes(CLASSES, labels, rule)
    assert explained == ["motor", "fdi"]
    decision = fit_pattern_decision(CLASSES, labels, scores, healthy, explained)
    assert decision.outputs == ("", "random_speed")  # a binary regression: explained against the one unexplained
    fresh, fresh_healthy, truth = _synthetic(rng, 20)
    named = [decision.decide(s, h) for s, h in zip(fresh, fresh_healthy)]
    assert named == truth
    assert np.array_equal(decision.indices(fresh.T, fresh_healthy.T), [CLASSES.index(t) for t in truth])
    assert PatternDecision.from_json(json.loads(json.dumps(decision.to_json()))).decide(fresh[0], fresh_healthy[0]) \
        == named[0]
    # every class explained: no decision of its own, the rule alone
    assert fit_pattern_decision(CLASSES, labels, scores, healthy, CLASSES) is None


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("pattern")
    config = ExperimentConfig().replace(sim={"duration": 30.0})
    generate(root / "d0", DatasetSpec(config, classes=CLASSES, per_class=8, seed=5), InlineExecutor())
    generate(root / "test", DatasetSpec(config, classes=CLASSES, per_class=6, seed=6), InlineExecutor())
    train(list(Dataset(root / "d0")), config, root / "model", TINY)
    return root


def test_a_random_speed_no_operator_explains_is_named_from_the_residual_pattern(trained):
    model = load_model(trained / "model")
    runs = list(Dataset(trained / "test"))
    truth = [run.label for run in runs]
    expert = model["transmissibility_extended"]
    # on these short runs the FDI operators may miss some of the validation runs too; the random speed's always
    assert "random_speed" not in expert.pattern_.explained and "motor" in expert.pattern_.explained
    assert model["transmissibility"].pattern_ is None
    with_pattern = expert.predict(runs)
    decision, expert.pattern_ = expert.pattern_, None
    rule = expert.predict(runs)
    expert.pattern_ = decision

    def named(predicted, label):
        return sum(p == t == label for p, t in zip(predicted, truth))

    assert named(with_pattern, "random_speed") == 6 >= named(rule, "random_speed")
    for label in ("motor", "fdi"):
        assert named(with_pattern, label) >= named(rule, label), label
    # the evaluation scores the same decisions
    assert model.evaluate(runs)["methods"]["transmissibility_extended"]["per_class"]["random_speed"]["correct"] == \
        named(with_pattern, "random_speed")


def test_the_online_stream_takes_the_pattern_decision_as_offline(trained):
    model = load_model(trained / "model")
    novice = model["dagger"]
    assert novice.pattern_ is not None
    for run in list(Dataset(trained / "test"))[::5]:
        online = OnlineClassifier(novice, run.robots)
        streamed = [online.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k], run.msg_seq[:, k]).index
                    for k in range(run.samples)]
        assert np.array_equal(streamed, novice.decisions(run))


def test_a_corrupt_pattern_file_is_refused_and_none_is_written_where_every_class_is_explained(trained, tmp_path):
    import shutil

    folder = tmp_path / "model"
    shutil.copytree(trained / "model", folder)
    (folder / PATTERN_FILE).write_text('{"kind": "qbot_lab.pattern", "methods": {"dagger": {"classes": 3}}}')
    with pytest.raises(CheckpointError, match="pattern-decision file"):
        load_model(folder)
    write_pattern_decisions(folder, {})
    assert not (folder / PATTERN_FILE).exists() and load_model(folder)["dagger"].pattern_ is None
