"""A trained model folder (``qbot-lab train``): its format, its experts and novices loaded safely, and scoring.

A model folder holds ``expert.json`` (both experts' taps, the D0 experiment's configuration and platform),
``novice_d0.{pt,json}``, ``round-NNN.{pt,json}`` per DAgger epoch, ``novice.{pt,json}`` (the final DAgger novice),
``aggregate-NNN.json`` (which rollout samples each epoch added), ``log.json`` and ``dagger.png``. Checkpoints are
``state_dict`` plus JSON, loaded with ``weights_only=True``."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.data.platforms import config_from_mapping
from qbot_lab.diagnosis.expert import TransmissibilityExpert
from qbot_lab.diagnosis.novice import CheckpointError, Novice
from qbot_lab.diagnosis.scoring import score
from qbot_lab.runs import Run, write_bytes

__all__ = ["load_model", "evaluate_model", "experiment_config", "read_expert_file", "write_expert_file", "TrainingLog"]

#: Table 2 method keys and where each comes from in a model folder.
METHODS = ("transmissibility", "transmissibility_extended", "novice_d0", "transmissibility_dagger")


def write_expert_file(folder: Path, extended: TransmissibilityExpert, paper: TransmissibilityExpert,
                      experiment: dict[str, Any], platform: str) -> None:
    """Write ``expert.json``: both experts, the configuration (as a mapping) and platform of the model's D0."""
    write_bytes(Path(folder) / "expert.json", json.dumps({"extended": extended.to_json(), "paper": paper.to_json(),
                                                          "experiment": experiment, "platform": platform}).encode())


class TrainingLog:
    """The per-epoch training log ``log.json``, rewritten atomically after every epoch: its ``entries`` and the
    ``header`` written beside them (the settings, classes and the experts' orders)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        saved = json.loads(self.path.read_text()) if self.path.exists() else {"epochs": []}
        self.entries: list[dict[str, Any]] = saved.pop("epochs")
        self.header: dict[str, Any] = saved

    def add(self, entry: dict[str, Any], header: dict[str, Any]) -> None:
        """Record epoch ``entry["epoch"]`` (dropping any later ones of an earlier, interrupted attempt)."""
        self.entries = [e for e in self.entries if e["epoch"] < entry["epoch"]] + [entry]
        write_bytes(self.path, json.dumps({**header, "epochs": self.entries}, indent=1).encode())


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


def experiment_config(folder: Path) -> Any:
    """The experiment configuration a model was trained under (its D0's; a testbed's or a CAV platoon's)."""
    saved = read_expert_file(folder)
    return config_from_mapping(saved["experiment"], saved.get("platform", "qbot"))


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
    """Every classifier of a model folder on ``runs``: per-class k/n, accuracy and confusion (``methods``), each
    run's per-class mean residual norm, the basis of its decision (``run_scores``), and classify times (s)."""
    import time

    model = load_model(folder)
    classes = model["transmissibility_dagger"].classes_
    truth = [run.label for run in runs]
    unknown = sorted(set(truth) - set(classes))
    if unknown:
        raise CheckpointError(f"the runs hold class(es) {', '.join(unknown)} the model was not trained on")
    methods, run_scores, timings = {}, {}, {}
    for key in METHODS:
        start = time.perf_counter()
        scores = [model[key].run_scores(run) for run in runs]
        timings[key] = time.perf_counter() - start
        predicted = [classes[int(np.argmin(s))] for s in scores]
        methods[key] = score(truth, predicted, classes)
        run_scores[key] = [[float(x) for x in s] for s in scores]
    return {"classes": classes, "methods": methods, "run_scores": run_scores, "classify_s": timings}
