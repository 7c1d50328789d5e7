"""Choosing settings by validation on held-out training runs, never by hand and never on the test set."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from qbot_lab.diagnosis.scoring import decide, score
from qbot_lab.errors import UnstableFitError
from qbot_lab.runs import Run

__all__ = ["search_sample", "validation_split", "margin", "select", "ranked"]


def search_sample(runs: Sequence[Run], per_class: int) -> list[Run]:
    """At most ``per_class`` runs of each class, evenly spread through its runs in order (all of them where it
    has no more): choosing settings needs a validation sample of a fixed size, not the whole of a large D0, whose
    every run the chosen settings are then fitted on."""
    runs = list(runs)
    by_class: dict[str, list[int]] = {}
    for i, run in enumerate(runs):
        by_class.setdefault(run.label, []).append(i)
    keep = []
    for indices in by_class.values():
        picks = np.unique(np.linspace(0, len(indices) - 1, min(per_class, len(indices))).round().astype(int))
        keep += [indices[i] for i in picks]
    return [runs[i] for i in sorted(keep)]


def validation_split(runs: Sequence[Run], fraction: float, rng: np.random.Generator) -> tuple[list[Run], list[Run]]:
    """Split runs into (fit, validation), stratified by class and fault location: ``fraction`` of each group
    held out, at least one run of every group kept for fitting."""
    fit, held = [], []

    def group_of(run: Run) -> tuple:
        return run.label, run.meta.get("fault", {}).get("location")

    for key in dict.fromkeys(group_of(run) for run in runs):
        group = [run for run in runs if group_of(run) == key]
        order = rng.permutation(len(group))
        cut = min(max(1, int(round(fraction * len(group)))), len(group) - 1)
        held += [group[i] for i in order[:cut]]
        fit += [group[i] for i in order[cut:]]
    return fit, held


#: Margins are clipped to +-this: a score ratio of e^10 is decisive, and a class the located robot cannot have
#: (an infinite score) must not make a mean infinite.
MARGIN_LIMIT = 10.0


def margin(scores: np.ndarray, true: int) -> float:
    """How clearly the true class wins: log of (lowest other score / true score), clipped to
    +-:data:`MARGIN_LIMIT`; > 0 when it wins."""
    others = np.delete(scores, true)
    with np.errstate(divide="ignore", invalid="ignore"):
        value = np.log(np.min(others) / scores[true])
    return float(np.clip(np.nan_to_num(value, nan=-MARGIN_LIMIT), -MARGIN_LIMIT, MARGIN_LIMIT))


def select(
    candidates: dict[str, Callable[[], Any]],
    fit_runs: Sequence[Run],
    validation_runs: Sequence[Run],
    classes: Sequence[str],
    tie: str = "mean",
) -> tuple[str, list[dict[str, Any]]]:
    """Fit every candidate expert on ``fit_runs``, score it on ``validation_runs``; the best has the highest
    accuracy, then the highest mean margin (``tie="mean"``) or the highest worst margin (``tie="worst"``: for a
    setting that moves a boundary between classes, where the mean gains on one side what it loses on the
    other). A candidate whose fit is unstable gets a row with its ``error`` and is never chosen. Returns the
    best's name and a row per candidate."""
    rows = []
    truth = [run.label for run in validation_runs]
    for name, make in candidates.items():
        try:
            expert = make().fit(fit_runs)
        except UnstableFitError as error:
            rows.append({"candidate": name, "error": str(error)})
            continue
        scores = [expert.run_scores(run) for run in validation_runs]
        predicted = [decide(s, expert.classes_) for s in scores]
        result = score(truth, predicted, classes)
        margins = [margin(s, expert.classes_.index(t)) for s, t in zip(scores, truth)]
        rows.append({"candidate": name, "accuracy": result["accuracy"], "mean_margin": float(np.mean(margins)),
                     "worst_margin": float(np.min(margins)), "per_class": result["per_class"]})
    order = ranked(rows, tie)
    if not order:
        raise UnstableFitError(f"every candidate ({', '.join(candidates)}) identified an unstable operator: "
                               f"{rows[-1]['error']}")
    return order[0], rows


def ranked(rows: Sequence[dict[str, Any]], tie: str = "mean") -> list[str]:
    """The fitted candidates of :func:`select`'s rows, best first (its order: accuracy, then the ``tie`` margin;
    the first listed wins a tie)."""
    fitted = [row for row in rows if "error" not in row]
    return [row["candidate"] for row in sorted(fitted, key=lambda row: (row["accuracy"], row[f"{tie}_margin"]),
                                               reverse=True)]
