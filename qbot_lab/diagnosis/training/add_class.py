"""Adding a fault class to a trained model without training it from scratch (paper Section 6): fit the new
class's operators, train networks for them alone, then continue DAgger with every class."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from qbot_lab.data.platforms import get_platform
from qbot_lab.diagnosis.training.dagger import DaggerRun, ValidationRuns, dagger_epochs, plot_log, save_final_novice
from qbot_lab.diagnosis.expert.classifier import Hypothesis, TransmissibilityExpert, _robot_operators
from qbot_lab.diagnosis.models import TrainingLog, read_expert_file, write_expert_file
from qbot_lab.diagnosis.operators.rational import RationalTransmissibility
from qbot_lab.diagnosis.novice.causal import Novice, operator_specs
from qbot_lab.diagnosis.training.rollouts import rollouts, training_samples
from qbot_lab.diagnosis.training.config import TrainingConfig, rollout_config
from qbot_lab.diagnosis.training.decisions import fit_pattern_decisions
from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run

__all__ = ["add_class", "operator_from_paper"]


def add_class(model: Path, new: Sequence[Run], old: Sequence[Run], config: Any, out: Path,
              settings: TrainingConfig = TrainingConfig(), progress: Callable[[str], None] | None = None
              ) -> dict[str, Any]:
    """Add a fault class to a trained model without retraining it from scratch (paper Section 6).

    1. Identify the new class's transmissibility operators on its runs ``new`` (seconds: least squares).
    2. Give the novice networks for the new operators, trained on ``new`` plus a sample ``old`` of the trained
       classes' runs (so they also learn what the new class's estimate looks like under other faults); the
       trained networks keep their weights.
    3. Continue DAgger for ``settings.dagger_epochs`` epochs with rollouts of every class, aggregating the expert's
       labels where the novice disagrees, and retrain every network on that aggregate and the new class's data.

    Returns a log with the compute spent (wall time, network-sample updates) for comparison with :func:`train`.
    """
    from qbot_lab.diagnosis.novice.networks import EnsembleMLP

    if not new:
        raise QbotLabError("no runs of the new class were given")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda text: None)
    started = time.perf_counter()
    model = Path(model)
    saved = read_expert_file(model)
    expert = TransmissibilityExpert.from_json(saved["extended"])
    paper = TransmissibilityExpert.from_json(saved["paper"])
    trained = Novice.load(model, "dagger")
    label = new[0].label
    if any(run.label != label for run in new) or label in trained.classes_:
        raise QbotLabError(f"give runs of one new class; the model already knows {', '.join(trained.classes_)}")
    template = expert.hypotheses_[0].operators[0]
    if isinstance(template, RationalTransmissibility):
        raise QbotLabError(f"{model}'s expert uses rational operators (a CAV model); adding a class to it is not "
                           "supported: train the classes together (qbot-lab train)")
    platform = get_platform(saved.get("platform", "qbot"))  # its yaw channel; whether the class holds messages
    lag, hold = label in platform.holding(), label in platform.dropping()
    # the new class's operators read the yaw channel the model's do (models made before the gyro read "w")
    turn = template.inputs[1][0] if len(template.inputs) > 1 else "w"
    # closed where its link delivers late, as the model's own classes are (models made before that: none is)
    punctual = not (lag or hold) and any(h.on_time for h in expert.hypotheses_)
    added = [Hypothesis(label, target, _robot_operators(target, template.d, template.r, template.ridge, lag,
                                                        platform.yaw, template.max_lag, yaw_signal=turn, hold=hold),
                        expert.hypotheses_[0].weights, on_time=punctual)
             for target in sorted({h.target for h in expert.hypotheses_})]
    for hypothesis in added:
        hypothesis.fit([run for run in new if hypothesis.matches(run)], old)
    expert.hypotheses_ += added
    paper_new = Hypothesis(label, None, [operator_from_paper(paper)])
    paper_new.fit(new)
    paper.hypotheses_.append(paper_new)
    classes = [*trained.classes_, label]
    novice = Novice(operator_specs(expert), classes, trained.params)
    index = {(s.site, s.output): i for i, s in enumerate(novice.specs)}
    old_pairs = [(index[(s.site, s.output)], i) for i, s in enumerate(trained.specs)]
    new_ids = [i for i, s in enumerate(novice.specs) if s.label == label]
    novice.net.copy_networks(trained.net, old_pairs)
    write_expert_file(out, expert, paper, saved["experiment"], saved.get("platform", "qbot"))
    say(f"fitted the {label} operators in {time.perf_counter() - started:.1f} s")

    # New networks alone: a small ensemble trained on new-class and old-class runs, then merged.
    x_all, y_all = training_samples([*new, *old], expert, novice, stride=settings.stride)
    small = EnsembleMLP(len(new_ids), x_all.shape[2], trained.params.hidden, seed=settings.seed + 11,
                        linear=trained.params.linear)
    small.set_scaling(x_all[new_ids], y_all[new_ids])
    small.fit(x_all[new_ids], y_all[new_ids], epochs=settings.d0_epochs, batch=settings.batch, lr=settings.lr,
              seed=settings.seed + 11)
    updates = len(new_ids) * x_all.shape[1] * settings.d0_epochs
    novice.net.copy_networks(small, list(zip(new_ids, range(len(new_ids)))))
    runs = [*new, *old]
    novice.calibrate(runs)
    novice.save(out, "novice_d0")
    log = TrainingLog(out / "log.json")
    header = {"settings": asdict(settings), "classes": classes, "added_class": label, "from_model": str(model),
              "d0_runs": len(runs)}
    validation = ValidationRuns(expert, rollouts(config, classes, settings.validation_per_class * len(classes),
                                                 settings.seed, 999), trained.params.window)
    log.add({"epoch": 0, "samples_aggregated": 0, "aggregate_size": int(x_all.shape[1]), "disagreement_rate": None,
             "validation": validation.score(novice)}, header)
    state = DaggerRun(out, rollout_config(config, settings), classes, expert, novice, runs, x_all, y_all,
                      x_all[:, :0], y_all[:, :0], settings, validation, log, header, say)
    updates += dagger_epochs(state, 0)
    averaged = save_final_novice(state, settings.dagger_epochs, {"epochs": settings.dagger_epochs,
                                                                  "added_class": label})
    plot_log(log.entries, out / "dagger.png")
    fit_pattern_decisions(out, validation.runs, say)
    wall = time.perf_counter() - started
    return {**header, "epochs": log.entries, "wall_s": wall, "network_sample_updates": updates, "averaged": averaged}


def operator_from_paper(paper: TransmissibilityExpert):
    """A fresh, unfitted copy of the paper expert's operator (same orders)."""
    from qbot_lab.diagnosis.operators.fir import FIRTransmissibility

    op = paper.hypotheses_[0].operators[0]
    return FIRTransmissibility(op.output, op.inputs, d=op.d, r=op.r, ridge=op.ridge)
