"""A sweep at tiny scale: two values of one axis, the JSON's shape, disjoint seeds, resuming an interrupted sweep."""

from __future__ import annotations

import json

import pytest

from qbot_lab.cli import main
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import make_executor
from qbot_lab.diagnosis.baselines import BASELINES
from qbot_lab.diagnosis.training.dagger import train
from qbot_lab.diagnosis.training.config import TrainingConfig
from qbot_lab.errors import ConfigError
from qbot_lab.sim.config import ExperimentConfig
from qbot_lab.study import sweep as sweep_module
from qbot_lab.study.axes import get_axis, parse_values
from qbot_lab.study.sweep import SweepError, sweep

pytestmark = pytest.mark.slow  # the fast tier (pytest -m "not slow") leaves these out

METHODS = {"transmissibility", "transmissibility_extended", "novice_d0", "dagger", *BASELINES}
VALUES = [0.02, 0.05]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny model and its D0 (30 runs per class: the baselines need more runs than features)."""
    root = tmp_path_factory.mktemp("sweep")
    generate(root / "d0", DatasetSpec(ExperimentConfig(), per_class=30, seed=0), make_executor("process", 2))
    runs = list(Dataset(root / "d0"))
    settings = TrainingConfig(hidden=(16, 16), d0_epochs=1, dagger_epochs=0, validation_per_class=1, stride=5,
                              search_per_class=10)
    train(runs, ExperimentConfig(), root / "model", settings)
    return root, runs


def _sweep(out, trained, **kwargs):
    root, runs = trained
    return sweep(out, root / "model", runs, "fault.amplitude", VALUES, 2, 5, lambda: make_executor("process", 2),
                 **kwargs)


@pytest.fixture(scope="module")
def swept(trained, tmp_path_factory):
    out = tmp_path_factory.mktemp("swept") / "s"
    return out, _sweep(out, trained)


def test_a_sweep_scores_every_method_at_every_value_on_runs_of_its_own(trained, swept):
    _, train_runs = trained
    folder, result = swept
    assert result["axis"] == "fault.amplitude" and result["values"] == VALUES and result["question"] == "fixed"
    assert result["complete"] and set(result["methods"]) == METHODS
    for method in result["methods"].values():
        assert len(method["accuracy"]) == 2 and all(0.0 <= a <= 1.0 for a in method["accuracy"])
        assert [set(p) for p in method["per_class"]] == [{"motor", "fdi", "delay"}] * 2
    assert [r["runs"] for r in result["runs"]] == [6, 6]
    seeds = [{run.meta["seed"] for run in Dataset(folder / r["dataset"])} for r in result["runs"]]
    assert not seeds[0] & seeds[1]
    assert not (seeds[0] | seeds[1]) & {run.meta["seed"] for run in train_runs}
    # each value's runs have that value
    for value, r in zip(VALUES, result["runs"]):
        run = Dataset(folder / r["dataset"]).run(0)
        assert run.meta["config"]["fault"]["motor"]["amplitude"] == value
        assert run.meta["config"]["fault"]["fdi"]["amplitude"] == value
    assert (folder / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((folder / "sweep.json").read_text())["methods"] == result["methods"]


def test_an_interrupted_sweep_resumes_keeping_the_finished_value(trained, swept, tmp_path, monkeypatch):
    whole = swept[1]
    calls = []
    score = sweep_module._score

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return score(*args, **kwargs)

    monkeypatch.setattr(sweep_module, "_score", interrupted)
    out = tmp_path / "again"
    with pytest.raises(KeyboardInterrupt):
        _sweep(out, trained)
    partial = json.loads((out / "sweep.json").read_text())
    assert not partial["complete"] and partial["values"] == VALUES[:1]
    kept = (out / "data" / "000" / "manifest.json").stat().st_mtime_ns
    monkeypatch.undo()
    again = _sweep(out, trained)
    assert (out / "data" / "000" / "manifest.json").stat().st_mtime_ns == kept
    assert again["methods"] == whole["methods"] and again["complete"]
    with pytest.raises(SweepError, match="asked otherwise"):
        sweep(out, trained[0] / "model", trained[1], "channel.loss", [0.1], 2, 5, lambda: make_executor("process", 1))


def test_axes_and_values_are_checked_before_any_work(trained, tmp_path, capsys):
    root, _ = trained
    with pytest.raises(ConfigError, match="unknown axis"):
        get_axis("channel.nothing").apply(ExperimentConfig(), 1.0)
    assert parse_values("0.2-0.6,1-3,5") == [(0.2, 0.6), (1.0, 3.0), 5.0]
    assert get_axis("lab.scale").apply(ExperimentConfig(), 0.0) == ExperimentConfig()
    assert get_axis("tolerance.scale").apply(ExperimentConfig(), 2.0).tolerance.mass == pytest.approx(0.1)
    out = tmp_path / "bad"
    for args, message in ((["--axis", "channel.loss", "--values", "0.5,1.5"], "channel.loss"),
                          (["--axis", "moon", "--values", "1"], "unknown axis"),
                          (["--axis", "channel.loss", "--values", "x"], "--values")):
        code = main(["sweep", "--model", str(root / "model"), "--train", str(root / "d0"), "--out", str(out),
                     "--per-class", "1", *args])
        err = capsys.readouterr().err.strip()
        assert code == 2 and message in err and len(err.splitlines()) == 1, err
        assert not out.exists()


def test_retrain_trains_a_model_and_the_baselines_at_each_value(trained, tmp_path):
    root, runs = trained
    settings = TrainingConfig(hidden=(8,), d0_epochs=1, dagger_epochs=0, validation_per_class=1, stride=10,
                              search_per_class=10)
    result = sweep(tmp_path / "r", root / "model", runs, "channel.loss", [0.2], 2, 9,
                   lambda: make_executor("process", 2), retrain=True, training=settings, train_per_class=30)
    assert result["question"] == "retrain" and result["complete"]
    (entry,) = result["runs"]
    assert entry["train_s"] > 0 and entry["baseline_fit_s"] > 0
    trained_at = json.loads((tmp_path / "r" / "models" / "000" / "expert.json").read_text())["experiment"]
    assert trained_at["channel"]["loss"] == 0.2  # the model was trained at the value, not the fixed one
    value_train = {r.meta["seed"] for r in Dataset(tmp_path / "r" / "train" / "000")}
    held_out = {r.meta["seed"] for r in Dataset(tmp_path / "r" / entry["dataset"])}
    assert not value_train & held_out


def test_with_calibrated_detectors_a_sweep_reports_how_detectable_each_class_is(trained, tmp_path):
    import shutil

    from qbot_lab.diagnosis.detection import calibrate_methods, healthy_runs
    from qbot_lab.diagnosis.models import load_model, write_detection
    from qbot_lab.study.sweep import describe_sweep

    root, runs = trained
    model = tmp_path / "model"
    shutil.copytree(root / "model", model)
    loaded = load_model(model)
    write_detection(model, calibrate_methods(loaded.classifiers, healthy_runs(loaded.config, 10, seed=3)),
                    {"tier": "design", "runs": 10})
    result = sweep(tmp_path / "s", model, runs, "fault.amplitude", VALUES, 2, 5, lambda: make_executor("process", 2))
    block = result["detection"]["dagger"]
    assert set(block["probability"]) == {"motor", "fdi", "delay"}
    assert all(len(p) == 2 and all(0.0 <= x <= 1.0 for x in p) for p in block["probability"].values())
    assert set(block["reaches"]["motor"]) == {"50", "95"} and "95 % at" in describe_sweep(result)


def test_the_value_a_detection_probability_reaches_is_interpolated():
    from qbot_lab.study.sweep import reaching

    assert reaching([0.1, 0.2, 0.5], [0.0, 0.4, 0.8], 0.5) == pytest.approx(0.2 + 0.3 * 0.1 / 0.4)
    assert reaching([0.1, 0.2], [0.6, 1.0], 0.5) == 0.1
    assert reaching([0.1, 0.2], [0.1, 0.2], 0.5) is None
    assert reaching([[1.0, 3.0], [3.0, 6.0]], [0.2, 0.9], 0.5) == "3-6"
