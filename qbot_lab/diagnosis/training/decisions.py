"""Fitting a trained model's decisions on the whole residual pattern (:mod:`qbot_lab.diagnosis.pattern`), for the
classes its operators do not explain, from labelled training runs."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from qbot_lab.diagnosis.pattern import PatternDecision, explained_classes, fit_pattern_decision
from qbot_lab.diagnosis.scoring import decide
from qbot_lab.runs import Run

__all__ = ["fit_pattern_decisions", "PATTERN_METHODS", "MOST_RUNS"]

#: The methods that get a pattern decision: the extended expert and its novices (the paper's operator keeps its rule).
PATTERN_METHODS = ("transmissibility_extended", "novice_d0", "dagger")
#: At most this many training runs, evenly spread, fit a decision (a regression on a few numbers needs no more).
MOST_RUNS = 300


def fit_pattern_decisions(folder: Path, runs: Sequence[Run], held_out: Sequence[Run] = (),
                          progress: Callable[[str], None] | None = None) -> dict[str, PatternDecision]:
    """Fit and write (``pattern.json``) the pattern decisions of the model in ``folder`` from its labelled fault
    ``runs`` (healthy ones are left out), or remove the file where none is needed: where the extended expert's
    rule names at least :data:`~qbot_lab.diagnosis.pattern.EXPLAINED_SHARE` of every class' ``held_out`` runs as
    it (runs its operators were not fitted on, such as the training's validation runs; ``runs`` where none are
    given). Otherwise one per method of :data:`PATTERN_METHODS`, each on its own norms, all with the expert's
    explained classes (the novices imitate its operators). Returns them."""
    from qbot_lab.diagnosis.models import load_model, write_pattern_decisions

    def fault_runs(found: Sequence[Run]) -> list[Run]:
        faulty = [run for run in found if run.label != "none"]
        return faulty[:: -(-len(faulty) // MOST_RUNS)] if faulty else []

    faulty, judged = fault_runs(runs), fault_runs(held_out) or fault_runs(runs)
    model = load_model(folder)
    classes = model.classes_
    expert = model[PATTERN_METHODS[0]]
    decided = [decide(expert.evidence(run).scores, classes) for run in judged]
    explained = explained_classes(classes, [run.label for run in judged], decided)
    decisions = {}
    if len(explained) < len(classes):
        if progress:
            progress(f"classes no operator explains: {', '.join(c for c in classes if c not in explained)}; "
                     f"fitting the decisions on the residual pattern on {len(faulty)} runs")
        for key in PATTERN_METHODS:
            evidence = [model[key].evidence(run) for run in faulty]
            decisions[key] = fit_pattern_decision(classes, [run.label for run in faulty],
                                                  [e.scores for e in evidence], [e.healthy for e in evidence],
                                                  explained)
    write_pattern_decisions(folder, decisions)
    return decisions
