"""An interrupted reproduction resumes at its first unfinished stage, on another number of workers, with the same
tables (a tiny scale: 30 training runs per class, networks of 16 x 16)."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from qbot_lab.diagnosis.training.config import TrainingConfig
from qbot_lab.study.reproduce import Scale, reproduce

pytestmark = pytest.mark.slow  # the fast tier (pytest -m "not slow") leaves these out

TINY = Scale("tiny", train_per_class=30, test_per_class=2, switching_segment=15.0,
             training=TrainingConfig(hidden=(16, 16), d0_epochs=1, dagger_epochs=1, rollouts=3, retrain_epochs=1,
                                     validation_per_class=1, stride=5, search_per_class=10))


def test_interrupted_reproduction_resumes_with_the_same_table_on_two_workers(tmp_path, monkeypatch):
    whole = reproduce(tmp_path / "whole", TINY, seed=0, workers=1)
    out = tmp_path / "again"

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("qbot_lab.study.switching.switching_experiment", interrupted)
    with pytest.raises(KeyboardInterrupt):
        reproduce(out, TINY, seed=0, workers=2)
    done = json.loads((out / "stages.json").read_text())["done"]
    assert list(done) == ["train_data", "test_data", "lab_data", "model", "model_lab", "evaluation"]
    kept = {p: p.stat().st_mtime_ns for p in (out / "data/train/manifest.json", out / "model/dagger.pt",
                                              out / "evaluation.json")}
    monkeypatch.undo()
    again = reproduce(out, TINY, seed=0, workers=2)
    assert {p: p.stat().st_mtime_ns for p in kept} == kept  # finished stages were not redone
    assert (out / "table2.md").read_text() == (tmp_path / "whole" / "table2.md").read_text()
    assert again["protocols"] == whole["protocols"] and again["switching"] == whole["switching"]


def test_the_lab_rollout_model_is_left_out_and_added_later(tmp_path):
    out = tmp_path / "paper_protocol"
    protocol_alone = replace(TINY, lab_rollouts=False)  # as the paper scale: the lab-rollout model when asked
    alone = reproduce(out, protocol_alone, seed=0, workers=2)
    assert list(json.loads((out / "stages.json").read_text())["done"]) == [
        "train_data", "test_data", "lab_data", "model", "evaluation", "switching", "report"]
    assert not (out / "model_lab").exists() and "dagger_lab_rollouts" not in alone
    assert all("dagger_lab" not in entry for entry in alone["protocols"].values())
    assert "lab-rollout" not in (out / "table2.md").read_text().lower()
    kept = {p: p.stat().st_mtime_ns for p in (out / "data/train/manifest.json", out / "model/dagger.pt")}
    both = reproduce(out, protocol_alone, seed=0, workers=2, lab_rollouts=True)  # the same folder, now with it
    assert {p: p.stat().st_mtime_ns for p in kept} == kept
    assert (out / "model_lab" / "dagger.pt").is_file() and (out / "figures" / "dagger_lab_rollouts.png").is_file()
    for name, entry in both["protocols"].items():
        assert entry["methods"] == alone["protocols"][name]["methods"]
        assert set(entry["dagger_lab"]) == {"novice_d0", "dagger"}
    assert both["dagger"] == alone["dagger"] and len(both["dagger_lab_rollouts"]) == len(both["dagger"])
