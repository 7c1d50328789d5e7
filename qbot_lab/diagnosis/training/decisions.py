"""Fitting a trained model's decisions on the whole residual pattern (:mod:`qbot_lab.diagnosis.pattern`), for the
classes its operators do not explain, from labelled held-out runs."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from qbot_lab.diagnosis.pattern import PatternDecision, explained_classes, fit_pattern_decision
from qbot_lab.diagnosis.scoring import decide
from qbot_lab.runs import Run

__all__ = ["fit_pattern_decisions", "PATTERN_METHODS", "MOST_RUNS"]

#: The methods that get a pattern decision: the extended expert and its novices (the paper's operator keeps its rule).
PATTERN_METHODS = ("transmissibility_extended", "novice_d0", "dagger")
#: At most this many runs, evenly spread, fit a decision (a regression on a few numbers needs no more).
MOST_RUNS = 300


def fit_pattern_decisions(folder: Path, runs: Sequence[Run],
                          progress: Callable[[str], None] | None = None) -> dict[str, PatternDecision]:
    """Fit and write (``pattern.json``) the pattern decisions of the model in ``folder`` from labelled fault
    ``runs`` its operators were not fitted on, all of one tier (a training's validation runs; healthy ones are left
    out), or remove the file where none is needed: where the extended expert's rule names at least
    :data:`~qbot_lab.diagnosis.pattern.EXPLAINED_SHARE` of every class' runs as it. Otherwise one per method of
    :data:`PATTERN_METHODS`, each on its own norms, all with the expert's explained classes (the novices imitate
    its operators). Held-out runs keep the operators' fit to their own runs out of the patterns, and one tier
    keeps the tier out of the decision: add-class's new runs come from the lab, its old ones from the design
    tier, and a regression on those learnt the tier. Returns the decisions."""
    from qbot_lab.diagnosis.models import load_model, write_pattern_decisions

    faulty = [run for run in runs if run.label != "none"]
    faulty = faulty[:: -(-len(faulty) // MOST_RUNS)] if faulty else []
    labels = [run.label for run in faulty]
    model = load_model(folder)
    classes = model.classes_
    expert = [model[PATTERN_METHODS[0]].evidence(run) for run in faulty]
    explained = explained_classes(classes, labels, [decide(e.scores, classes) for e in expert])
    decisions = {}
    if len(explained) < len(classes):
        if progress:
            progress(f"classes no operator explains: {', '.join(c for c in classes if c not in explained)}; "
                     f"fitting the decisions on the residual pattern on {len(faulty)} held-out runs")
        for key in PATTERN_METHODS:
            evidence = expert if key == PATTERN_METHODS[0] else [model[key].evidence(run) for run in faulty]
            decisions[key] = fit_pattern_decision(classes, labels, [e.scores for e in evidence],
                                                  [e.healthy for e in evidence], explained)
    write_pattern_decisions(folder, decisions)
    return decisions
