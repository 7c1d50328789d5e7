"""The transmissibility experts on simulated runs: the extended one classifies, the paper's is reported as is."""

from __future__ import annotations

import json

import numpy as np
import pytest

from qbot_lab.cli import main
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import InlineExecutor
from qbot_lab.diagnosis.expert.classifier import extended_expert, fault_target, paper_expert
from qbot_lab.diagnosis.expert.fitting import evaluate_experts
from qbot_lab.diagnosis.scoring import score
from qbot_lab.errors import QbotLabError

CLASSES = ["motor", "fdi", "delay"]


@pytest.fixture(scope="module")
def data(config, tmp_path_factory):
    root = tmp_path_factory.mktemp("expert")
    for name, per_class, seed in (("train", 12, 10), ("test", 6, 11)):
        generate(root / name, DatasetSpec(config, per_class=per_class, seed=seed), InlineExecutor())
    return root, list(Dataset(root / "train")), list(Dataset(root / "test"))


@pytest.mark.slow
def test_extended_expert_classifies_held_out_runs(data):
    _, train, test = data
    expert = extended_expert(CLASSES).fit(train)
    result = score([r.label for r in test], expert.predict(test), CLASSES)
    assert result["correct"] >= 17, result
    assert all(v["correct"] >= 5 for v in result["per_class"].values()), result
    assert [expert.locate(r) for r in test] == [fault_target(r) for r in test], "the fault is located"


@pytest.mark.slow
def test_a_fault_that_begins_mid_run_is_classified_from_its_onset(data, config):
    from qbot_lab.sim.experiment import simulate

    _, train, _ = data
    expert = extended_expert(CLASSES).fit(train)
    (run,) = simulate(config.replace(fault={"name": "delay", "onset": 25.0, "delay": {"links": [1]}}), [5])
    onset = int(round(25.0 / (run.t[1] - run.t[0])))
    assert np.array_equal(expert.run_scores(run, since=0), expert.run_scores(run))
    since = expert.run_scores(run, since=onset)
    assert expert.classes_[int(np.argmin(since))] == "delay", since
    assert expert.locate(run, since=onset) == 2


@pytest.mark.slow
def test_papers_expert_is_weaker_as_theory_says(data):
    """With one operator per class over mixed locations, qbot2's speed from qbot1's and qbot3's is the same
    transmissibility for a motor fault in qbot2 and FDI on link 1 (see expert.py): near chance."""
    _, train, test = data
    paper = score([r.label for r in test], paper_expert(CLASSES).fit(train).predict(test), CLASSES)
    extended = score([r.label for r in test], extended_expert(CLASSES).fit(train).predict(test), CLASSES)
    assert paper["accuracy"] < extended["accuracy"] - 0.2


@pytest.mark.slow
def test_a_saved_expert_decides_as_the_original(data):
    import json

    from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert

    _, train, test = data
    expert = extended_expert(CLASSES).fit(train)
    copy = TransmissibilityExpert.from_json(json.loads(json.dumps(expert.to_json())))
    for run in test[:4]:
        assert np.array_equal(copy.run_scores(run), expert.run_scores(run))


@pytest.mark.slow
def test_per_sample_decisions_and_norms(data):
    _, train, test = data
    expert = extended_expert(CLASSES).fit(train)
    run = test[0]
    norms = expert.class_norms(run, expert.locate(run))
    assert norms.shape == (3, run.samples)
    decisions = expert.decisions(run)
    defined = decisions >= 0
    assert defined.sum() > 300 and np.all(decisions[~defined] == -1)
    assert np.mean(decisions[defined] == CLASSES.index(run.label)) > 0.8


@pytest.mark.slow
def test_evaluation_reports_both_experts_and_the_ablation(data, tmp_path, capsys):
    root, _, _ = data
    out = tmp_path / "r.json"
    assert main(["expert", "--train", str(root / "train"), "--test", str(root / "test"), "--out", str(out)]) == 0
    results = json.loads(out.read_text())
    for key in ("transmissibility", "transmissibility_extended"):
        assert set(results[key]["per_class"]) == set(CLASSES)
        assert 0 <= results[key]["accuracy"] <= 1
    assert [row["candidate"] for row in results["ablation_on_validation"]][0] == "paper operator"
    assert "successes" in capsys.readouterr().out


def _truncated(run, samples):
    import dataclasses

    return dataclasses.replace(run, t=run.t[:samples], v=run.v[:, :samples], yaw_rate=run.yaw_rate[:, :samples],
                               v_ref=run.v_ref[:samples], v_des=run.v_des[:, :samples],
                               pose=run.pose[:, :samples], msg_seq=run.msg_seq[:, :samples])


@pytest.mark.slow
def test_bad_input_is_refused(data):
    import dataclasses

    _, train, test = data
    expert = extended_expert(CLASSES).fit(train)
    other = _truncated(train[0], 200)
    with pytest.raises(QbotLabError, match="different lengths"):
        extended_expert(CLASSES).fit([*train, other])
    assert expert.predict([other])[0] in CLASSES, "a fitted expert classifies runs of any sufficient length"
    with pytest.raises(QbotLabError, match="fewer than"):
        expert.predict([_truncated(train[0], 60)])
    nan = dataclasses.replace(train[1], v=np.where(np.arange(501) == 7, np.nan, train[1].v))
    with pytest.raises(QbotLabError, match="NaN"):
        expert.predict([nan])
    unlabelled = [dataclasses.replace(r, label="unknown", meta={**r.meta, "fault": {}}) for r in test[:6]]
    assert expert.predict(unlabelled) == expert.predict(test[:6]), "the expert never reads a run's label"
    with pytest.raises(QbotLabError, match="fewer than"):
        extended_expert(CLASSES).fit([_truncated(r, 100) for r in train])
    with pytest.raises(QbotLabError, match="shares"):
        evaluate_experts(train, train[:3])


def test_the_order_search_reads_a_fixed_sample_of_a_large_d0():
    from types import SimpleNamespace

    from qbot_lab.diagnosis.expert.selection import search_sample

    runs = [SimpleNamespace(label=label, index=i) for i, label in enumerate(["motor", "fdi", "delay"] * 7)]
    assert search_sample(runs, 7) == runs  # a D0 no larger than the sample is searched whole
    sample = search_sample(runs, 3)
    assert [r.label for r in sample] == ["motor", "fdi", "delay"] * 3
    # evenly spread through each class, first and last included, in D0's order
    assert [r.index for r in sample if r.label == "motor"] == [0, 9, 18]
    assert [r.index for r in sample if r.label == "delay"] == [2, 11, 20]


def test_a_rational_order_unstable_on_all_training_runs_gives_way_to_the_next_best():
    from types import SimpleNamespace

    from qbot_lab.diagnosis.expert.fitting import _fit_rational
    from qbot_lab.diagnosis.expert.selection import select
    from qbot_lab.errors import UnstableFitError

    classes = ["motor", "fdi", "delay"]
    train = [SimpleNamespace(label=label) for label in classes * 4]
    fit, held = train[:9], train[9:]

    class Fake:  # order n's validation margin grows with n; order 8 is unstable on all of train, 9 on anything
        def __init__(self, rational, lag_weight=1.0, **_):
            self.n, self.classes_ = rational, classes

        def fit(self, runs):
            if self.n == 9 or (self.n == 8 and len(runs) == len(train)):
                raise UnstableFitError(f"unstable denominator (na={self.n})")
            return self

        def run_scores(self, run):
            return np.where(np.array(classes) == run.label, 1.0, 1.0 + self.n)

    make = lambda c, **kw: Fake(**kw)  # noqa: E731
    best, rows = select({f"n={n}": (lambda n=n: Fake(n)) for n in (4, 8, 9)}, fit, held, classes)
    assert best == "n=8" and "error" in rows[2] and "accuracy" not in rows[2]
    settings, rows, expert, _ = _fit_rational(make, classes, 10, 50, 100, ("v1",), (4, 8, 9), fit, held, train)
    assert expert.n == 4 and settings["rational"] == 4 and settings["rational_refused"] == [8]
    assert any(row["candidate"] == "rational n=8 on all training runs" for row in rows)
    with pytest.raises(UnstableFitError, match="every rational order"):
        _fit_rational(make, classes, 10, 50, 100, ("v1",), (8, 9), fit, held, train)
