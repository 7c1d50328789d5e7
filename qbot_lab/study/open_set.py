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

from qbot_lab.diagnosis.open_set import UNKNOWN, calibrate_rejector, patterns
from qbot_lab.errors import QbotLabError
from qbot_lab.figures import pyplot, save_png
from qbot_lab.runs import Run

__all__ = ["open_set", "score_open_set", "format_open_set", "plot_open_set", "smallest_calibration", "check_zoo",
           "zoo_of", "ZOO"]

#: The fault zoo's classes, scored in this order unless told otherwise (a platform's: :func:`zoo_of`).
ZOO = ("bias", "scaling", "stale", "random_speed", "stop", "replay", "torque", "encoder")


def zoo_of(platform: str) -> tuple[str, ...]:
    """The zoo classes ``platform`` simulates (the CAV platoon's: the message attacks and the torque loss)."""
    from qbot_lab.data.platforms import fault_classes

    return tuple(name for name in ZOO if name in fault_classes(platform))


def open_set(model: Path, out: Path, zoo: Sequence[str] | None = None, per_class: int = 40,
             calibration_per_class: int = 100, alpha: float = 0.02, seed: int = 0, workers: int = 1,
             train: Sequence[Run] = (), tier: float | None = None, commission_per_class: int = 0,
             baselines: dict[str, Any] | None = None, progress=None) -> dict[str, Any]:
    """The open-set evaluation of the model in folder ``model``: calibration runs of its training tier
    (``calibration_per_class`` per known class), ``per_class`` runs of each known and each ``zoo`` class (default:
    every zoo class of the model's platform) on the lab tier at ``lab.scale`` ``tier`` (0: the training tier;
    default 1, and 0 for the CAV platoon, which has one tier), and with ``train`` (the model's D0) the eight
    baselines beside its methods (or ``baselines`` fitted on it already); with ``commission_per_class``, as many
    more scoring-tier runs per known class calibrate the answer a second time (the commissioned row; their labels
    are not read). The datasets go to ``out/data`` (resumed if there); ``open_set.json``, ``open_set.md`` and
    ``open_set.png`` to ``out``."""
    from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
    from qbot_lab.data.executors import make_executor
    from qbot_lab.data.platforms import platform_of
    from qbot_lab.diagnosis.baselines import fit_baselines
    from qbot_lab.diagnosis.models import load_model
    from qbot_lab.diagnosis.open_set import check_alpha
    from qbot_lab.runs import write_bytes
    from qbot_lab.sim.config import lab_tier

    check_alpha(alpha)
    trained = load_model(model)
    known, platform = tuple(trained.classes_), platform_of(trained.config)
    zoo = tuple(zoo) if zoo else zoo_of(platform)
    check_zoo(zoo, known, platform=platform)
    if per_class < 1 or commission_per_class < 0:
        raise QbotLabError("--per-class must be at least 1 and --commission-per-class at least 0")
    if platform != "qbot" and (tier or commission_per_class):
        raise QbotLabError(f"the {platform} platform has one tier: --lab-scale and --commission-per-class do not "
                           f"apply to its models")
    tier = 1.0 if tier is None and platform == "qbot" else float(tier or 0.0)
    needed = smallest_calibration(alpha)
    for flag, value in (("--calibration-per-class", calibration_per_class), ("--commission-per-class",
                                                                             commission_per_class or needed)):
        if value < needed:
            raise QbotLabError(f"{flag} {value} is too few for alpha {alpha:g}: a p-value reaches alpha only among "
                               f"{needed} or more runs of a class")
    scored = lab_tier(trained.config, tier)  # at 0 the configuration itself, whatever its platform
    specs = {"calibration": DatasetSpec(trained.config, classes=known, per_class=calibration_per_class,
                                        seed=seed + 11),
             "known": DatasetSpec(scored, classes=known, per_class=per_class, seed=seed + 12),
             "zoo": DatasetSpec(scored, classes=tuple(zoo), per_class=per_class, seed=seed + 13)}
    if commission_per_class:
        specs["commission"] = DatasetSpec(scored, classes=known, per_class=commission_per_class, seed=seed + 14)
    for spec in specs.values():  # every setting refused before any run is simulated
        for label in spec.classes:
            spec.config_for(label)
    if baselines is None and train:  # and the baselines fitted (or refused) too
        baselines = fit_baselines(train, seed)
    runs = {}
    for name, spec in specs.items():
        generate(out / "data" / name, spec, make_executor("process", workers),
                 progress=(lambda done, total, name=name: progress(f"{name} data", done, total)) if progress else None)
        runs[name] = list(Dataset(out / "data" / name))
    classifiers = {key: trained[key] for key in ("transmissibility_extended", "novice_d0", "dagger")}
    classifiers.update(baselines or {})
    zoo_runs = {name: [run for run in runs["zoo"] if run.label == name] for name in zoo}
    detectors = {"training": trained.detectors, "commissioned": trained.commissioned or trained.detectors}
    result = score_open_set(classifiers, runs["calibration"], runs["known"], zoo_runs, alpha,
                            runs.get("commission", ()), detectors)
    result.update(known_classes=list(known), tier={"lab_scale": tier}, per_class=per_class, seed=seed)
    write_bytes(out / "open_set.json", json.dumps(result, indent=1).encode())
    write_bytes(out / "open_set.md", (format_open_set(result, markdown=True) + "\n").encode())
    plot_open_set(result, out / "open_set.png")
    return result


def check_zoo(zoo: Sequence[str], known: Sequence[str], required: bool = True, platform: str = "qbot") -> None:
    """Refuse a zoo class the platform lacks or the model knows, and, where ``required``, an empty list (any fault
    class but ``none`` and ``switching`` may be one: ``dos``, for a model without it)."""
    from qbot_lab.data.platforms import fault_classes

    unknown_names = [name for name in zoo if name not in fault_classes(platform) or name in ("none", "switching")]
    if unknown_names or (required and not zoo):
        raise QbotLabError(f"unknown zoo class {unknown_names[0]!r}; known: {', '.join(zoo_of(platform))}"
                           if unknown_names else "name at least one zoo class")
    if set(zoo) & set(known):
        raise QbotLabError(f"{sorted(set(zoo) & set(known))[0]!r} is one of the model's classes, not unknown to it")


def smallest_calibration(alpha: float) -> int:
    """The fewest calibration runs of a class among which a conformal p-value, 1 / (n + 1) at its smallest, can be
    at most ``alpha``."""
    return max(1, int(np.ceil(1.0 / alpha - 1.0 - 1e-9)))


def score_open_set(classifiers: dict[str, Any], calibration: Sequence[Run], known: Sequence[Run],
                   zoo: dict[str, Sequence[Run]], alpha: float, commission: Sequence[Run] = (),
                   detectors: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Every classifier (method key -> classifier, the baselines' fitted pipelines too) calibrated on
    ``calibration`` (the ``training`` row) and, with ``commission`` runs of the known classes on the scoring tier,
    calibrated on those instead (the ``commissioned`` row), scored on the ``known`` runs and each zoo class' runs.
    ``detectors``: per row, method key -> a calibrated detector, whose first alarm a run's pattern starts from
    (:func:`~qbot_lab.diagnosis.open_set.patterns`; a method without one is judged on the whole run)."""
    calibrations = {"training": calibration, **({"commissioned": commission} if commission else {})}
    rows: dict[str, dict[str, Any]] = {row: {} for row in calibrations}
    truth = [run.label for run in known]
    for key, classifier in classifiers.items():
        evidence: dict[Any, dict[str, tuple]] = {}  # per detector (None: none), the scored runs' patterns, once
        for row, runs in calibrations.items():
            detector = (detectors or {}).get(row, {}).get(key)
            if detector not in evidence:
                evidence[detector] = {"known": patterns(classifier, known, detector),
                                      **{name: (*patterns(classifier, zoo_runs, detector), _seeds(zoo_runs))
                                         for name, zoo_runs in zoo.items()}}
            rejector = calibrate_rejector(classifier, runs, alpha, detector=detector)
            rows[row][key] = {**_score(rejector, evidence[detector], truth), "from_alarm": detector is not None}
    return {"alpha": alpha, "calibration_runs": len(calibration), "commission_runs": len(commission),
            "rows": rows}


def _seeds(runs: Sequence[Run]) -> list[int]:
    return [int(run.meta["seed"]) for run in runs]


def _score(rejector, evidence: dict[str, tuple], truth: list[str]) -> dict[str, Any]:
    """One method under one rejector: the known runs' accuracy and coverage, each zoo class' answers, the seeds of
    its runs answered unknown (``flagged``: the runs a lab would label and add) and the AUROC of its p-values
    against the known runs'."""
    from sklearn.metrics import roc_auc_score

    decided, known = evidence["known"]
    known_p = rejector.p_values(decided, known)
    answers = rejector.labelled(decided, known_p)
    classes = sorted(set(truth))
    block: dict[str, Any] = {"known": {
        "runs": len(truth),
        "closed_accuracy": float(np.mean([d == t for d, t in zip(decided, truth)])),
        "accuracy": float(np.mean([a == t for a, t in zip(answers, truth)])),
        "coverage": float(np.mean([a != UNKNOWN for a in answers])),
        "coverage_by_class": {c: float(np.mean([a != UNKNOWN for a, t in zip(answers, truth) if t == c]))
                              for c in classes},
    }, "zoo": {}}
    for name, found in evidence.items():
        if name == "known":
            continue
        zoo_decided, zoo_evidence, seeds = found
        p = rejector.p_values(zoo_decided, zoo_evidence)
        zoo_answers = rejector.labelled(zoo_decided, p)
        block["zoo"][name] = {
            "runs": len(zoo_answers),
            "unknown": float(np.mean([a == UNKNOWN for a in zoo_answers])),
            "named": {c: float(np.mean([a == c for a in zoo_answers])) for c in classes},
            "flagged": [seed for seed, a in zip(seeds, zoo_answers) if a == UNKNOWN],
            "auroc": float(roc_auc_score(np.r_[np.zeros(len(known_p)), np.ones(len(p))], -np.r_[known_p, p])),
        }
    return block


def format_open_set(result: dict[str, Any], markdown: bool = False) -> str:
    """Per row (training-tier calibration, commissioned): the known classes (closed accuracy, accuracy with
    rejection, coverage) per method, and per zoo class and method the share answered unknown with the AUROC."""
    from qbot_lab.diagnosis.scoring import format_table

    parts = [f"alpha {result['alpha']:g}; calibrated on {result['calibration_runs']} held-out training-tier runs"
             + (f", commissioned on {result['commission_runs']} scoring-tier runs" if result["commission_runs"]
                else "")]
    for row, methods in result["rows"].items():
        known = [[key, f"{m['known']['closed_accuracy']:.1%}", f"{m['known']['accuracy']:.1%}",
                  f"{m['known']['coverage']:.1%}"] for key, m in methods.items()]
        zoo = list(next(iter(methods.values()))["zoo"])
        table = [[key, *(f"{m['zoo'][name]['unknown']:.0%} ({m['zoo'][name]['auroc']:.2f})" for name in zoo)]
                 for key, m in methods.items()]
        parts += [f"{row} calibration: known classes",
                  format_table(["method", "closed-set accuracy", "accuracy, unknown on", "coverage"], known,
                               markdown=markdown),
                  f"{row} calibration: zoo runs answered unknown (AUROC)",
                  format_table(["method", *zoo], table, markdown=markdown)]
        judged = [key for key, m in methods.items() if m.get("from_alarm")]
        if judged:
            parts.append(f"{row} calibration: runs judged from their detector's first alarm on: {', '.join(judged)}")
    return "\n\n".join(parts)


def plot_open_set(result: dict[str, Any], path: Path) -> None:
    """Per row, one bar group per zoo class: each method's share of its runs answered unknown, AUROC above."""
    plt = pyplot()
    rows = result["rows"]
    first = next(iter(rows.values()))
    zoo = list(next(iter(first.values()))["zoo"])
    fig, axes = plt.subplots(len(rows), 1, figsize=(max(7.0, 1.4 * len(zoo)), 3.4 * len(rows)), squeeze=False)
    for ax, (row, methods) in zip(axes[:, 0], rows.items()):
        width = 0.8 / len(methods)
        for i, (key, m) in enumerate(methods.items()):
            x = np.arange(len(zoo)) + (i - (len(methods) - 1) / 2) * width
            shares = [100 * m["zoo"][name]["unknown"] for name in zoo]
            ax.bar(x, shares, width, label=f"{key} (coverage {m['known']['coverage']:.0%})")
            for xi, share, name in zip(x, shares, zoo):
                ax.text(xi, share + 1, f"{m['zoo'][name]['auroc']:.2f}", ha="center", va="bottom", fontsize=5,
                        rotation=90)
        ax.set_xticks(np.arange(len(zoo)), zoo)
        ax.set_ylim(0, 125)
        ax.set_ylabel("answered unknown (%)")
        ax.set_title(f"{row} calibration, alpha {result['alpha']:g} (AUROC above the bars)", fontsize=9)
        ax.legend(fontsize=6, ncol=3, loc="upper left")
    save_png(fig, path)
