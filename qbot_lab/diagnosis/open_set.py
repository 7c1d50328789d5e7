"""Faults nobody trained for: a classifier answers ``unknown`` where its run fits none of the classes it knows.

Each run gets a nonconformity score for the class the classifier decides: how much of the run's departure from
the healthy platoon that class leaves unexplained. For the transmissibility methods (the expert and its
novices) it is the decided class' residual norm relative to the located robot's healthy norm, both means over
the run: a known fault breaks the healthy relation (a large healthy norm) and fits its own hypothesis (a small
class norm), a fault of another kind breaks the healthy relation and fits no hypothesis (a ratio near 1), and a
noisier tier raises both norms alike. For a baseline it is 1 minus its top class probability (its decision
function's top value, for the SVMs, which have no probabilities).

The scores are turned into conformal p-values (Mondrian: one calibration set per decided class; crepes'
:class:`~crepes.ConformalClassifier`) on held-out labelled runs of the training tier; a run whose p-value is at
most ``alpha`` is ``unknown``. On runs like the calibration runs a known run is then answered ``unknown`` with
probability at most ``alpha`` (Vovk, Gammerman and Shafer, *Algorithmic Learning in a Random World*, 2005).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run

__all__ = ["UNKNOWN", "DEFAULT_ALPHA", "check_alpha", "nonconformity", "Rejector", "calibrate_rejector"]

#: The answer for a run that fits none of the known classes.
UNKNOWN = "unknown"
#: The share of known runs the rejection may answer ``unknown``, unless told otherwise.
DEFAULT_ALPHA = 0.02


def check_alpha(alpha: float) -> float:
    """Refuse an ``alpha`` that is not a number in (0, 1)."""
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0.0 < alpha < 1.0:
        raise QbotLabError(f"alpha must lie in (0, 1), got {alpha!r}")
    return float(alpha)


def nonconformity(classifier: Any, runs: Sequence[Run]) -> tuple[list[str], np.ndarray]:
    """Per run, the class ``classifier`` decides and its nonconformity score (module docstring), shape (runs,)."""
    from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert
    from qbot_lab.diagnosis.novice.causal import Novice

    if isinstance(classifier, (TransmissibilityExpert, Novice)):
        decided, scores = zip(*(_unexplained(classifier, run) for run in runs)) if runs else ((), ())
        return list(decided), np.asarray(scores, dtype=float)
    from qbot_lab.diagnosis.baselines import run_features

    x = np.stack([run_features(run) for run in runs])
    top = classifier.predict_proba(x) if hasattr(classifier, "predict_proba") else classifier.decision_function(x)
    return [str(label) for label in classifier.predict(x)], 1.0 - np.max(top, axis=1)


def _unexplained(classifier: Any, run: Run) -> tuple[str, float]:
    """The decided class and its mean norm over the located robot's mean healthy norm."""
    from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert

    if isinstance(classifier, TransmissibilityExpert):
        target = classifier.locate(run)
        scores = np.nanmean(classifier.class_norms(run, target, per_sample=False), axis=1)
        detector = next(d for d in classifier.detectors_ if d.target == target)
        healthy = float(np.nanmean(detector.norm(run, classifier.window)))
    else:
        norms = classifier.group_norms(run)
        scores = classifier._run_scores(run, norms)
        window = classifier.params.window
        relative = [norms[d][window:].mean() / level for d, level in zip(classifier.detectors,
                                                                          classifier.detector_levels_)]
        healthy = float(norms[classifier.detectors[int(np.argmax(relative))]][window:].mean())
    best = int(np.argmin(scores))
    return classifier.classes_[best], float(scores[best]) / max(healthy, 1e-12)


@dataclass(frozen=True)
class Rejector:
    """Conformal rejection of unknown faults: per decided class, the calibration runs' scores, and ``alpha``."""

    scores: dict[str, list[float]]
    alpha: float

    def p_values(self, decided: Sequence[str], scores: np.ndarray) -> np.ndarray:
        """Per run, the conformal p-value of its score among the calibration runs decided as the same class
        (0 for a class no calibration run was decided as)."""
        from crepes import ConformalClassifier

        p = np.zeros(len(decided))
        for label, calibration in self.scores.items():
            mine = np.array([d == label for d in decided])
            if mine.any():
                conformal = ConformalClassifier().fit(np.asarray(calibration))
                p[mine] = conformal.predict_p(np.asarray(scores)[mine, None], smoothing=False)[:, 0]
        return p

    def answers(self, decided: Sequence[str], scores: np.ndarray) -> list[str]:
        """Each run's decided class, or ``unknown`` where its p-value is at most ``alpha``."""
        p = self.p_values(decided, scores)
        return [UNKNOWN if value <= self.alpha else label for label, value in zip(decided, p)]

    def to_json(self) -> dict[str, Any]:
        return {"alpha": self.alpha, "scores": self.scores}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Rejector:
        try:
            return cls({str(k): [float(x) for x in v] for k, v in data["scores"].items()}, check_alpha(data["alpha"]))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise QbotLabError(f"not a saved rejector: {exc}") from None


def calibrate_rejector(classifier: Any, runs: Sequence[Run], alpha: float = DEFAULT_ALPHA) -> Rejector:
    """The rejector of ``classifier`` from held-out labelled runs of its known classes (the training tier's)."""
    check_alpha(alpha)
    if not runs:
        raise QbotLabError("calibrating the unknown answer needs held-out runs of the known classes")
    decided, scores = nonconformity(classifier, runs)
    by_class: dict[str, list[float]] = {}
    for label, score in zip(decided, scores):
        by_class.setdefault(label, []).append(float(score))
    return Rejector({label: sorted(values) for label, values in by_class.items()}, alpha)
