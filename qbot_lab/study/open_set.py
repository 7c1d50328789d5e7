"""Open-set evaluation: a model trained on known classes, scored against every class of the fault zoo in turn.

Per method, the unknown answer is calibrated on held-out runs of the training tier (:mod:`qbot_lab.diagnosis.open_set`)
and scored on runs of the scoring tier: on the known classes, the share answered right (an ``unknown`` counts as
wrong) against the closed-set accuracy, and the coverage (runs not answered ``unknown``); per zoo class, the share
answered ``unknown``, the share misnamed as each known class, and the AUROC of the nonconformity score (that
class' runs against the known runs).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.diagnosis.open_set import UNKNOWN, calibrate_rejector, nonconformity
from qbot_lab.errors import QbotLabError
from qbot_lab.figures import pyplot, save_png
from qbot_lab.runs import Run

__all__ = ["open_set", "score_open_set", "format_open_set", "plot_open_set", "ZOO"]

#: The fault zoo's classes, scored in this order unless told otherwise.
ZOO = ("bias", "scaling", "stale", "random_speed", "stop", "replay", "torque")


def open_set(model: Path, out: Path, zoo: Sequence[str] = ZOO, per_class: int = 40, calibration_per_class: int = 100,
             alpha: float = 0.02, seed: int = 0, workers: int = 1, train: Sequence[Run] = (), tier: float = 1.0,
             progress=None) -> dict[str, Any]:
    """The open-set evaluation of the model in folder ``model``: calibration runs of its training tier
    (``calibration_per_class`` per known class), ``per_class`` runs of each known and each ``zoo`` class on the
    lab tier at ``lab.scale`` ``tier`` (0: the training tier), and with ``train`` (the model's D0) the eight
    baselines beside its methods. The datasets go to ``out/data`` (resumed if there); ``open_set.json``,
    ``open_set.md`` and ``open_set.png`` to ``out``."""
    from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
    from qbot_lab.data.executors import make_executor
    from qbot_lab.diagnosis.baselines import fit_baselines
    from qbot_lab.diagnosis.models import load_model
    from qbot_lab.diagnosis.open_set import check_alpha
    from qbot_lab.runs import write_bytes
    from qbot_lab.sim.config import lab_tier
    from qbot_lab.sim.faults import fault_names

    check_alpha(alpha)
    trained = load_model(model)
    known = tuple(trained.classes_)
    unknown_names = [name for name in zoo if name not in fault_names()]
    if unknown_names or not zoo:
        raise QbotLabError(f"unknown zoo class {unknown_names[0]!r}; known: {', '.join(ZOO)}" if unknown_names
                           else "name at least one zoo class")
    if set(zoo) & set(known):
        raise QbotLabError(f"{sorted(set(zoo) & set(known))[0]!r} is one of the model's classes, not unknown to it")
    if per_class < 1 or calibration_per_class < 1:
        raise QbotLabError("--per-class and --calibration-per-class must be at least 1")
    scored = lab_tier(trained.config, tier)
    specs = {"calibration": DatasetSpec(trained.config, classes=known, per_class=calibration_per_class,
                                        seed=seed + 11),
             "known": DatasetSpec(scored, classes=known, per_class=per_class, seed=seed + 12),
             "zoo": DatasetSpec(scored, classes=tuple(zoo), per_class=per_class, seed=seed + 13)}
    for spec in specs.values():  # every setting refused before any run is simulated
        for label in spec.classes:
            spec.config_for(label)
    runs = {}
    for name, spec in specs.items():
        generate(out / "data" / name, spec, make_executor("process", workers),
                 progress=(lambda done, total, name=name: progress(f"{name} data", done, total)) if progress else None)
        runs[name] = list(Dataset(out / "data" / name))
    classifiers = {key: trained[key] for key in ("transmissibility_extended", "novice_d0", "dagger")}
    if train:
        classifiers.update(fit_baselines(train, seed))
    zoo_runs = {name: [run for run in runs["zoo"] if run.label == name] for name in zoo}
    result = score_open_set(classifiers, runs["calibration"], runs["known"], zoo_runs, alpha)
    result.update(known_classes=list(known), tier={"lab_scale": tier}, per_class=per_class, seed=seed)
    write_bytes(out / "open_set.json", json.dumps(result, indent=1).encode())
    write_bytes(out / "open_set.md", (format_open_set(result, markdown=True) + "\n").encode())
    plot_open_set(result, out / "open_set.png")
    return result


def score_open_set(classifiers: dict[str, Any], calibration: Sequence[Run], known: Sequence[Run],
                   zoo: dict[str, Sequence[Run]], alpha: float) -> dict[str, Any]:
    """Every classifier (method key -> classifier, the baselines' fitted pipelines too) calibrated on
    ``calibration`` and scored on the ``known`` runs and each zoo class' runs (module docstring)."""
    from sklearn.metrics import roc_auc_score

    methods = {}
    truth = [run.label for run in known]
    for key, classifier in classifiers.items():
        rejector = calibrate_rejector(classifier, calibration, alpha)
        decided, scores = nonconformity(classifier, known)
        answers = rejector.answers(decided, scores)
        classes = sorted(set(truth))
        block: dict[str, Any] = {"known": {
            "runs": len(known),
            "closed_accuracy": float(np.mean([d == t for d, t in zip(decided, truth)])),
            "accuracy": float(np.mean([a == t for a, t in zip(answers, truth)])),
            "coverage": float(np.mean([a != UNKNOWN for a in answers])),
            "coverage_by_class": {c: float(np.mean([a != UNKNOWN for a, t in zip(answers, truth) if t == c]))
                                  for c in classes},
        }, "zoo": {}}
        for name, runs in zoo.items():
            zoo_decided, zoo_scores = nonconformity(classifier, runs)
            zoo_answers = rejector.answers(zoo_decided, zoo_scores)
            labels = np.r_[np.zeros(len(scores)), np.ones(len(zoo_scores))]
            block["zoo"][name] = {
                "runs": len(runs),
                "unknown": float(np.mean([a == UNKNOWN for a in zoo_answers])),
                "named": {c: float(np.mean([a == c for a in zoo_answers])) for c in classes},
                "auroc": float(roc_auc_score(labels, np.r_[scores, zoo_scores])),
            }
        methods[key] = block
    return {"alpha": alpha, "calibration_runs": len(calibration), "methods": methods}


def format_open_set(result: dict[str, Any], markdown: bool = False) -> str:
    """Two tables: the known classes (closed accuracy, accuracy with rejection, coverage) per method, and per zoo
    class and method the share answered unknown with the AUROC."""
    from qbot_lab.diagnosis.scoring import format_table

    methods = result["methods"]
    known = [[key, f"{m['known']['closed_accuracy']:.1%}", f"{m['known']['accuracy']:.1%}",
              f"{m['known']['coverage']:.1%}"] for key, m in methods.items()]
    zoo = list(next(iter(methods.values()))["zoo"])
    rows = [[name, *(f"{m['zoo'][name]['unknown']:.0%} ({m['zoo'][name]['auroc']:.2f})" for m in methods.values())]
            for name in zoo]
    head = f"alpha {result['alpha']:g}, calibrated on {result['calibration_runs']} held-out training-tier runs"
    return "\n\n".join([head,
                        format_table(["method", "closed-set accuracy", "accuracy, unknown on", "coverage"], known,
                                     markdown=markdown),
                        format_table(["zoo class", *(f"{k}: unknown (AUROC)" for k in methods)], rows,
                                     markdown=markdown)])


def plot_open_set(result: dict[str, Any], path: Path) -> None:
    """One bar group per zoo class: each method's share of its runs answered unknown, AUROC written above."""
    plt = pyplot()
    methods = result["methods"]
    zoo = list(next(iter(methods.values()))["zoo"])
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(zoo) * max(1, len(methods)) / 3), 3.6))
    width = 0.8 / len(methods)
    for i, (key, m) in enumerate(methods.items()):
        x = np.arange(len(zoo)) + (i - (len(methods) - 1) / 2) * width
        shares = [100 * m["zoo"][name]["unknown"] for name in zoo]
        ax.bar(x, shares, width, label=key)
        for xi, share, name in zip(x, shares, zoo):
            ax.text(xi, share + 1, f"{m['zoo'][name]['auroc']:.2f}", ha="center", va="bottom", fontsize=6,
                    rotation=90)
    ax.set_xticks(np.arange(len(zoo)), zoo)
    ax.set_ylim(0, 118)
    ax.set_ylabel("answered unknown (%)")
    ax.set_title(f"Open set, alpha {result['alpha']:g} (AUROC above the bars)")
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    save_png(fig, path)
