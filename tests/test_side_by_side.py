"""Two trainings side by side: an error in one stops the other and reaches the caller (the same models as
trainings one after the other are checked by ``test_reproduce_resume.py``, whose second call runs them so)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from qbot_lab.data.dataset import Dataset, DatasetError, DatasetSpec, generate
from qbot_lab.data.executors import InlineExecutor
from qbot_lab.diagnosis.training.side_by_side import TrainingJob, train_side_by_side
from qbot_lab.diagnosis.training.config import TrainingConfig

pytestmark = pytest.mark.slow  # the fast tier (pytest -m "not slow") leaves these out


def test_an_error_in_one_training_stops_the_other_and_is_raised(tmp_path, config):
    generate(tmp_path / "d0", DatasetSpec(config, per_class=4, seed=0), InlineExecutor())
    endless = TrainingConfig(hidden=(8,), d0_epochs=1, dagger_epochs=1000, rollouts=3, validation_per_class=1,
                             stride=5, search_per_class=4)
    first = TrainingJob("model", tmp_path / "d0", config, tmp_path / "model", endless)
    second = replace(first, name="model_lab", data=tmp_path / "missing", out=tmp_path / "model_lab",
                     start_from=tmp_path / "model")
    lines, finished = [], []
    with pytest.raises(DatasetError, match="missing has no manifest"):
        train_side_by_side(first, second, 2, lines.append, finished.append)
    assert finished == []  # the first training was stopped, not waited for
    assert "  [model_lab] starts from model's D0 stage" in lines
    assert (tmp_path / "model" / "novice_d0.pt").is_file() and len(Dataset(tmp_path / "d0")) == 12
