"""Faults nobody trained for: a classifier answers ``unknown`` where its run fits none of the classes it knows.

For the transmissibility methods (the expert and its novices) a run's *residual pattern* is the log of every
class' mean residual norm at the located robot and of every robot's healthy norm relative to its healthy level:
a known fault fits its own hypothesis, breaks the healthy relation where it enters and leaves the rest as the
calibration runs of that class left them; a fault of another kind leaves another pattern (a stopped sender breaks
the FDI hypothesis further than injected noise does, a weakened motor turns its robot without the noise a motor
fault's yaw has). Per decided class, a Gaussian fitted to the patterns of held-out runs of the known classes
gives the run's nonconformity, its Mahalanobis distance; for a baseline it is 1 minus its top
class probability (its decision function's top value, for the SVMs, which have no probabilities).

Nonconformity scores become conformal p-values against the same runs' cross-validated scores (Mondrian: one
calibration set per decided class; crepes' :class:`~crepes.ConformalClassifier`); a run whose p-value is at most
``alpha`` is ``unknown``. On runs like the calibration runs a known run is then answered ``unknown`` with
probability close to ``alpha`` (at most 2 ``alpha`` for cross-conformal scores; Vovk, Gammerman and Shafer,
*Algorithmic Learning in a Random World*, 2005). The runs are those of the training tier, or a lab's own runs of
the known classes (commissioning): on another tier than its calibration runs' the guarantee is gone.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.diagnosis.pattern import label_of, residual_pattern
from qbot_lab.errors import QbotLabError
from qbot_lab.folders import read_kind
from qbot_lab.runs import Run, write_bytes

__all__ = ["UNKNOWN", "DEFAULT_ALPHA", "check_alpha", "patterns", "residual_pattern", "Rejector",
           "calibrate_rejector", "fit_rejector", "UNKNOWN_FILE",
           "write_rejectors", "read_rejectors"]

#: The answer for a run that fits none of the known classes.
UNKNOWN = "unknown"
#: The share of known runs the rejection may answer ``unknown``, unless told otherwise.
DEFAULT_ALPHA = 0.02


def check_alpha(alpha: float) -> float:
    """Refuse an ``alpha`` that is not a number in (0, 1)."""
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0.0 < alpha < 1.0:
        raise QbotLabError(f"alpha must lie in (0, 1), got {alpha!r}")
    return float(alpha)


def patterns(classifier: Any, runs: Sequence[Run], detector: Any = None) -> tuple[list[str], np.ndarray]:
    """Per run, the class ``classifier`` decides and its evidence: the residual pattern (module docstring) of a
    transmissibility method, (runs, classes + robots); a baseline's class probabilities (decision function, for
    the SVMs), (runs, classes). With a transmissibility method's calibrated ``detector``
    (:class:`~qbot_lab.diagnosis.detection.Detector`), both the decision and the pattern are the run's from its
    first alarm on (:func:`~qbot_lab.diagnosis.detection.since_alarm`; the whole run's where none rose), so that
    a fault which begins mid-run is judged by what it does, not diluted by the healthy stretch before it."""
    if _transmissibility(classifier):
        found = [_pattern(classifier, run, detector) for run in runs]
        return [label for label, _ in found], np.array([row for _, row in found]).reshape(len(runs), -1)
    from qbot_lab.diagnosis.baselines import run_features

    x = np.stack([run_features(run) for run in runs])
    top = classifier.predict_proba(x) if hasattr(classifier, "predict_proba") else classifier.decision_function(x)
    return [str(label) for label in classifier.predict(x)], np.asarray(top, dtype=float)


def _pattern(classifier: Any, run: Run, detector: Any = None) -> tuple[str, np.ndarray]:
    """The decided class and the log residual pattern of one run (from ``detector``'s first alarm on)."""
    from qbot_lab.diagnosis.detection import since_alarm, statistic

    alarm = None if detector is None else detector.alarm(statistic(classifier, run, detector))
    since = 0 if alarm is None else since_alarm(classifier, run, alarm)  # the windows that begin there or later
    evidence = classifier.evidence(run, since=since)
    return label_of(classifier, evidence), residual_pattern(evidence.scores, evidence.healthy)


def _transmissibility(classifier: Any) -> bool:
    from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert
    from qbot_lab.diagnosis.novice.causal import Novice

    return isinstance(classifier, (TransmissibilityExpert, Novice))


@dataclass(frozen=True)
class Rejector:
    """Conformal rejection of unknown faults: per decided class, the Gaussian of its residual patterns (``means``
    and ``precisions``; none for a baseline), the calibration runs' nonconformity ``scores``, and ``alpha``."""

    scores: dict[str, list[float]]
    alpha: float
    means: dict[str, list[float]] = field(default_factory=dict)
    precisions: dict[str, list[list[float]]] = field(default_factory=dict)

    def nonconformity(self, decided: Sequence[str], evidence: np.ndarray) -> np.ndarray:
        """Per run, how badly its evidence fits its decided class: the Mahalanobis distance of its pattern to the
        class' Gaussian (infinite for a class without one), or 1 minus a baseline's top probability."""
        evidence = np.asarray(evidence, dtype=float)
        if not self.means:
            return 1.0 - evidence.max(axis=1) if len(evidence) else np.zeros(0)
        out = np.full(len(decided), np.inf)
        for i, label in enumerate(decided):
            if label in self.means:
                gap = evidence[i] - np.asarray(self.means[label])
                out[i] = float(np.sqrt(gap @ np.asarray(self.precisions[label]) @ gap))
        return out

    def p_values(self, decided: Sequence[str], evidence: np.ndarray) -> np.ndarray:
        """Per run, the conformal p-value of its nonconformity among the calibration runs decided as the same
        class (0 for a class no calibration run was decided as)."""
        from crepes import ConformalClassifier

        scores = self.nonconformity(decided, evidence)
        p = np.zeros(len(decided))
        for label, calibration in self.scores.items():
            mine = np.array([d == label for d in decided], dtype=bool)
            if mine.any():
                conformal = ConformalClassifier().fit(np.asarray(calibration))
                p[mine] = conformal.predict_p(scores[mine, None], smoothing=False)[:, 0]
        return p

    def answers(self, decided: Sequence[str], evidence: np.ndarray) -> list[str]:
        """Each run's decided class, or ``unknown`` where its p-value is at most ``alpha``."""
        return self.labelled(decided, self.p_values(decided, evidence))

    def labelled(self, decided: Sequence[str], p: np.ndarray) -> list[str]:
        """Each run's decided class, or ``unknown`` where its p-value ``p`` is at most ``alpha``."""
        return [UNKNOWN if value <= self.alpha else label for label, value in zip(decided, p)]

    def to_json(self) -> dict[str, Any]:
        return {"alpha": self.alpha, "scores": self.scores, "means": self.means, "precisions": self.precisions}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Rejector:
        try:
            return cls({str(k): [float(x) for x in v] for k, v in data["scores"].items()}, check_alpha(data["alpha"]),
                       {str(k): [float(x) for x in v] for k, v in data.get("means", {}).items()},
                       {str(k): [[float(x) for x in row] for row in v] for k, v in data.get("precisions", {}).items()})
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise QbotLabError(f"not a saved rejector: {exc}") from None


def _by_class(decided: Sequence[str], scores: np.ndarray) -> dict[str, list[float]]:
    by_class: dict[str, list[float]] = {}
    for label, score in zip(decided, scores):
        by_class.setdefault(label, []).append(float(score))
    return {label: sorted(values) for label, values in by_class.items()}


def calibrate_rejector(classifier: Any, runs: Sequence[Run], alpha: float = DEFAULT_ALPHA, folds: int = 5,
                       ridge: float = 1e-2, detector: Any = None) -> Rejector:
    """The rejector of ``classifier`` from held-out runs of its known classes (their labels are not read), their
    patterns from ``detector``'s first alarm on where one is given (:func:`patterns`).

    A transmissibility method's Gaussians are fitted to every run's pattern per decided class (``ridge`` added
    to each covariance's diagonal); the calibration scores are cross-conformal: each run's distance to the
    Gaussians fitted without its fold (``folds`` of them), so that every run calibrates and none is scored by a
    fit it took part in (Vovk, "Cross-conformal predictors", 2015). A baseline's scores are its runs' own.
    """
    check_alpha(alpha)
    if len(runs) < folds:
        raise QbotLabError(f"calibrating the unknown answer needs at least {folds} held-out runs of the known "
                           f"classes, got {len(runs)}")
    decided, evidence = patterns(classifier, runs, detector)
    return fit_rejector(decided, evidence, alpha, gaussian=_transmissibility(classifier), folds=folds, ridge=ridge)


def fit_rejector(decided: Sequence[str], evidence: np.ndarray, alpha: float = DEFAULT_ALPHA, gaussian: bool = True,
                 folds: int = 5, ridge: float = 1e-2) -> Rejector:
    """:func:`calibrate_rejector` from the runs' decided classes and evidence (:func:`patterns`); ``gaussian``
    False for a baseline's probabilities."""
    check_alpha(alpha)
    evidence = np.asarray(evidence, dtype=float)
    if not gaussian:
        return Rejector(_by_class(decided, Rejector({}, alpha).nonconformity(decided, evidence)), alpha)
    fold = np.arange(len(decided)) % folds
    scores = np.full(len(decided), np.inf)
    for k in range(folds):
        held, rest = np.flatnonzero(fold == k), np.flatnonzero(fold != k)
        fitted = _gaussians([decided[i] for i in rest], evidence[rest], alpha, ridge)
        scores[held] = fitted.nonconformity([decided[i] for i in held], evidence[held])
    whole = _gaussians(decided, evidence, alpha, ridge)
    return Rejector(_by_class(decided, scores), alpha, whole.means, whole.precisions)


def _gaussians(decided: Sequence[str], evidence: np.ndarray, alpha: float, ridge: float) -> Rejector:
    """A rejector holding the per-class Gaussians of ``evidence`` (no calibration scores yet)."""
    means, precisions = {}, {}
    for label in dict.fromkeys(decided):
        rows = evidence[[i for i, d in enumerate(decided) if d == label]]
        covariance = np.cov(rows.T) if len(rows) > 1 else np.zeros((rows.shape[1],) * 2)
        means[label] = rows.mean(axis=0).tolist()
        precisions[label] = np.linalg.inv(covariance + ridge * np.eye(rows.shape[1])).tolist()
    return Rejector({}, alpha, means, precisions)


#: A model folder's unknown answer for its online novices (``qbot-lab detect --unknown``).
UNKNOWN_FILE = "unknown.json"


def write_rejectors(folder: Path, rejectors: dict[str, Rejector], about: dict[str, Any]) -> None:
    """Write ``unknown.json`` into a model folder: the online unknown answer per novice and how it was
    calibrated (``about``: its ``evidence`` in samples, the runs, alpha)."""
    data = {"kind": "qbot_lab.unknown", "schema_version": 1, "calibration": about,
            "methods": {key: rejector.to_json() for key, rejector in rejectors.items()}}
    write_bytes(Path(folder) / UNKNOWN_FILE, json.dumps(data, indent=1).encode())


def read_rejectors(folder: Path) -> tuple[dict[str, Rejector], dict[str, Any]]:
    """The online unknown answers of a model folder's ``unknown.json`` (empty where it has none) and how they were
    calibrated."""
    def parse(data: dict) -> tuple[dict[str, Rejector], dict[str, Any]]:
        about = dict(data["calibration"], evidence=int(data["calibration"]["evidence"]))
        return {key: Rejector.from_json(value) for key, value in data["methods"].items()}, about

    found = read_kind(Path(folder) / UNKNOWN_FILE, "qbot_lab.unknown", parse, "an unknown-answer file")
    return found if found is not None else ({}, {})
