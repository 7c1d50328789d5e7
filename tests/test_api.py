"""The Python surface: a lazy facade, scikit-learn's estimator conventions, a trainer a script drives round by
round, the model object, and the README's quickstart run as written."""

from __future__ import annotations

import copy
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import qbot_lab
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.diagnosis.training.config import TrainingConfig

README = Path(__file__).resolve().parents[1] / "README.md"
TINY = TrainingConfig(history=40, hidden=(32, 32), d0_epochs=2, dagger_epochs=2, rollouts=3, retrain_epochs=1,
                      validation_per_class=1, stride=4)


def test_import_is_light_and_every_export_resolves():
    # what makes an import slow is what it pulls in: none of the heavy dependencies may come with it
    # (benchmarks/bench_import.py measures the time itself)
    code = ("import sys, qbot_lab\n"
            "heavy = [m for m in ('torch', 'sklearn', 'mujoco', 'cv2', 'meshcat', 'matplotlib', 'scipy', 'numba')"
            " if m in sys.modules]\n"
            "print(heavy)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]", done.stdout
    for name in qbot_lab.__all__:
        assert getattr(qbot_lab, name) is not None, name
    assert set(qbot_lab.__all__) <= set(dir(qbot_lab))
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        qbot_lab.nothing_here  # noqa: B018


@pytest.fixture(scope="module")
def d0(tmp_path_factory):
    root = tmp_path_factory.mktemp("api")
    generate(root / "d0", DatasetSpec(qbot_lab.ExperimentConfig(), per_class=8, seed=20))
    return list(Dataset(root / "d0"))


def test_fitting_the_expert_leaves_the_hypotheses_it_was_handed_alone(d0):
    from qbot_lab.diagnosis.expert.classifier import extended_expert

    expert = extended_expert(["motor", "fdi", "delay"])
    before = copy.deepcopy(expert.hypotheses)
    assert expert.fit(d0) is expert
    for handed, kept in zip(expert.hypotheses, before):
        assert handed.hold_gate == kept.hold_gate
        assert not hasattr(handed.operators[0], "taps_")  # still unfitted: fit worked on its own copies
    assert hasattr(expert.hypotheses_[0].operators[0], "taps_")
    assert set(expert.predict(d0[:3])) <= set(expert.classes_)


def test_the_novice_fits_as_an_estimator(d0):
    from qbot_lab.diagnosis.expert.classifier import extended_expert
    from qbot_lab.diagnosis.novice.causal import Novice, NoviceParams, operator_specs
    from qbot_lab.diagnosis.training.rollouts import training_samples

    expert = extended_expert(["motor", "fdi", "delay"]).fit(d0)
    novice = Novice(operator_specs(expert), expert.classes_, NoviceParams(hidden=(16,)))
    x, y = training_samples(d0, expert, novice, stride=8)
    assert novice.fit(x, y, epochs=2) is novice and len(novice.losses_) == 2
    assert novice.partial_fit(x, y, epochs=1) is novice and len(novice.losses_) == 1


@pytest.mark.slow
def test_dagger_round_by_round_resumes_to_the_same_model(d0, tmp_path):
    from qbot_lab.diagnosis.training.dagger import DaggerTrainer, train
    from qbot_lab.errors import QbotLabError

    config = qbot_lab.ExperimentConfig()
    trainer = DaggerTrainer(d0, config, tmp_path / "rounds", TINY).start()
    assert trainer.round_num == 0
    with pytest.raises(QbotLabError, match="start the trainer"):
        DaggerTrainer(d0, config, tmp_path / "other", TINY).extend_and_update()
    entry = trainer.extend_and_update()
    assert entry["epoch"] == 1 and (tmp_path / "rounds" / "round-001.pt").is_file()
    # a trainer made again on the folder (a new process, say) goes on after round 1
    again = DaggerTrainer(d0, config, tmp_path / "rounds", TINY).start()
    assert again.round_num == 1
    again.extend_and_update()
    with pytest.raises(QbotLabError, match="are done"):
        again.extend_and_update()
    model = again.finish()
    whole = train(d0, config, tmp_path / "whole", TINY)
    for name in ("novice_d0.pt", "round-001.pt", "round-002.pt", "dagger.pt", "expert.json"):
        assert (tmp_path / "rounds" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name
    assert model.predict(d0[::6]) == whole.predict(d0[::6])
    # trained in a temporary folder: the model lives in memory alone
    floating = train(d0, config, None, TINY)
    assert floating.folder is None and floating.predict(d0[::6]) == whole.predict(d0[::6])


@pytest.mark.slow
def test_a_model_folder_of_an_older_version_loads(d0, tmp_path):
    from qbot_lab.diagnosis.training.dagger import train

    model = train(d0, qbot_lab.ExperimentConfig(), tmp_path / "new", TINY)
    old = tmp_path / "old"
    shutil.copytree(tmp_path / "new", old)
    for suffix in (".pt", ".json"):  # the DAgger novice was saved as novice.* before it had one name
        (old / f"dagger{suffix}").rename(old / f"novice{suffix}")
    loaded = qbot_lab.load_model(old)
    assert loaded.predict(d0[::4]) == model.predict(d0[::4])
    assert loaded["transmissibility_dagger"] is loaded["dagger"]  # results' older key
    assert loaded.decisions(d0[0])[-1] in loaded.classes_
    with pytest.raises(qbot_lab.QbotLabError, match="offline expert"):
        loaded.stream(method="transmissibility")
    assert json.loads((old / "log.json").read_text())["epochs"][-1]["epoch"] == 2


def _quickstart() -> str:
    """The README's Python quickstart: the first ``python`` block after its heading."""
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## Python quickstart"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.mark.slow
def test_the_readme_quickstart_runs_as_written(tmp_path, monkeypatch, capsys):
    code = _quickstart()
    assert 10 <= len(code.strip().splitlines()) <= 20
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(code, "README.md quickstart", "exec"), namespace)
    model, run, decision = namespace["model"], namespace["run"], namespace["decision"]
    assert (tmp_path / "model" / "dagger.pt").is_file()
    (predicted,) = model.predict(run)
    assert predicted in model.classes_
    # online, one sample at a time, it decides as the whole-run decisions do
    assert decision.label == model.decisions(run)[-1]
    assert np.isfinite(decision.norms).all()
    printed = capsys.readouterr().out
    assert predicted in printed
