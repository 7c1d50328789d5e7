"""A trained model folder (``qbot-lab train``): its experts and novices, loaded safely and scored."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .config import ExperimentConfig, from_mapping
from .evaluation import score
from .expert import TransmissibilityExpert
from .novice import CheckpointError, Novice
from .runs import Run

__all__ = ["load_model", "evaluate_model", "experiment_config", "read_expert_file"]

#: Table 2 method keys and where each comes from in a model folder.
METHODS = ("transmissibility", "transmissibility_extended", "novice_d0", "transmissibility_dagger")


def read_expert_file(folder: Path) -> dict[str, Any]:
    """``expert.json`` of a model folder: both experts' taps and the experiment configuration of its D0."""
    path = Path(folder) / "expert.json"
    if not path.is_file():
        raise CheckpointError(f"{folder} is not a trained model folder (no expert.json)")
    try:
        saved = json.loads(path.read_text(encoding="utf-8"))
        for key in ("paper", "extended", "experiment"):
            saved[key]
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{path} is not the expert file of a trained model (corrupt, or lacks {exc})") from None
    return saved


def experiment_config(folder: Path) -> ExperimentConfig:
    """The experiment configuration a model was trained under (its D0's)."""
    return from_mapping(read_expert_file(folder)["experiment"])


def load_model(folder: Path) -> dict[str, Any]:
    """The four classifiers of a model folder, keyed as in Table 2."""
    folder = Path(folder)
    saved = read_expert_file(folder)
    return {
        "transmissibility": TransmissibilityExpert.from_json(saved["paper"]),
        "transmissibility_extended": TransmissibilityExpert.from_json(saved["extended"]),
        "novice_d0": Novice.load(folder, "novice_d0")[0],
        "transmissibility_dagger": Novice.load(folder, "novice")[0],
    }


def evaluate_model(folder: Path, runs: Sequence[Run]) -> dict[str, Any]:
    """Per-class k/n and accuracy of every classifier of a model folder on ``runs``."""
    model = load_model(folder)
    classes = model["transmissibility_dagger"].classes_
    truth = [run.label for run in runs]
    unknown = sorted(set(truth) - set(classes))
    if unknown:
        raise CheckpointError(f"the runs hold class(es) {', '.join(unknown)} the model was not trained on")
    return {"classes": classes, "methods": {key: score(truth, model[key].predict(runs), classes) for key in METHODS}}
