"""The decision on the whole residual pattern, for classes that no operator explains.

The transmissibility rule names the class whose hypothesis leaves the smallest residual. A fault whose signals
no operator can model (a speed drawn anew in every message, a wheel that loses torque without noise) is not
explained by its own hypothesis either, so the rule names it about as often as chance. Its residual pattern
still sets it apart: every class' norm and every robot's healthy norm, as a whole (a random speed raises them
all far beyond an injected signal).

A class is *explained* when the rule names at least :data:`EXPLAINED_SHARE` of its own held-out runs (a
training's validation runs) as it. Where every class is, the rule decides alone, unchanged. Otherwise a
multinomial logistic regression on the log residual pattern (:func:`residual_pattern`, standardised) learns,
from the same runs' labels, to tell each unexplained class from the explained ones taken together; where it
says "explained", the rule decides. The explained classes so keep the rule's invariance to the tier's noise
level, which a classifier on the norms' sizes lacks: trained on the design tier, a random forest on the whole
pattern of the paper's three classes named 67 % of their lab-tier runs, where the rule names 100 %.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from qbot_lab.diagnosis.scoring import decide
from qbot_lab.errors import QbotLabError

__all__ = ["EXPLAINED_SHARE", "residual_pattern", "PatternDecision", "explained_classes", "fit_pattern_decision",
           "label_of", "pick"]

#: The share of its own held-out runs the minimum-norm rule must name as a class for it to be explained.
EXPLAINED_SHARE = 0.9


def residual_pattern(scores: np.ndarray, healthy: np.ndarray) -> np.ndarray:
    """The log residual pattern of mean class norms ``scores`` at the located robot and every robot's mean healthy
    norm relative to its level ``healthy``; a class closed on the run (a gated hypothesis, an infinite norm) is
    held at a large finite one."""
    return np.log(np.clip(np.concatenate([scores, healthy]), 1e-12, 1e6))


def explained_classes(classes: Sequence[str], labels: Sequence[str], decided: Sequence[str],
                      share: float = EXPLAINED_SHARE) -> list[str]:
    """The classes whose runs (``labels``) the minimum-norm rule (``decided``) names as themselves at least
    ``share`` of the time (a class without runs among them counts as explained: nothing speaks against the rule)."""
    labels, decided = np.asarray(labels), np.asarray(decided)
    return [c for c in classes if not (labels == c).any() or np.mean(decided[labels == c] == c) >= share]


@dataclass(frozen=True)
class PatternDecision:
    """The decision for a bank with unexplained classes (module docstring): its ``classes`` in the classifier's
    order, the ``explained`` ones, and the logistic regression's ``outputs`` (``""`` for "explained", then each
    unexplained class), standardisation (``mean``, ``scale``) and ``coef`` (outputs, features), ``intercept``."""

    classes: tuple[str, ...]
    explained: tuple[str, ...]
    outputs: tuple[str, ...]
    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: np.ndarray

    @functools.cached_property
    def _named(self) -> np.ndarray:
        """Per output of the regression, the class it names (index into :attr:`classes`; -1: "explained")."""
        return np.array([self.classes.index(c) if c else -1 for c in self.outputs])

    def indices(self, scores: np.ndarray, healthy: np.ndarray) -> np.ndarray:
        """Per column, the decided class (index into :attr:`classes`) from class norms ``scores`` (classes, N) and
        relative healthy norms ``healthy`` (robots, N), both positive (a closed class infinite)."""
        scores, healthy = np.asarray(scores, dtype=float), np.asarray(healthy, dtype=float)
        z = (residual_pattern(scores, healthy).T - self.mean) / self.scale
        named = self._named[np.argmax(z @ self.coef.T + self.intercept, axis=1)]
        return np.where(named >= 0, named, np.argmin(scores, axis=0))

    def decide(self, scores: np.ndarray, healthy: np.ndarray) -> str:
        """A run's class from its mean class norms ``scores`` (classes,) and mean relative healthy norms."""
        return self.classes[int(self.indices(np.asarray(scores)[:, None], np.asarray(healthy)[:, None])[0])]

    def to_json(self) -> dict[str, Any]:
        return {"classes": list(self.classes), "explained": list(self.explained), "outputs": list(self.outputs),
                "mean": self.mean.tolist(), "scale": self.scale.tolist(), "coef": self.coef.tolist(),
                "intercept": self.intercept.tolist()}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PatternDecision:
        try:
            decision = cls(tuple(map(str, data["classes"])), tuple(map(str, data["explained"])),
                           tuple(map(str, data["outputs"])), *(np.asarray(data[k], dtype=float)
                                                                for k in ("mean", "scale", "coef", "intercept")))
        except (KeyError, TypeError, ValueError) as exc:
            raise QbotLabError(f"not a saved pattern decision: {exc}") from None
        if not set(decision.explained) <= set(decision.classes) or decision.coef.ndim != 2 \
                or decision.coef.shape[1] != decision.mean.size:
            raise QbotLabError("not a saved pattern decision: its classes or shapes disagree")
        return decision


def fit_pattern_decision(classes: Sequence[str], labels: Sequence[str], scores: np.ndarray, healthy: np.ndarray,
                         explained: Sequence[str]) -> PatternDecision | None:
    """The decision learnt from held-out runs' ``labels``, mean class norms ``scores`` (runs, classes) and mean
    relative healthy norms ``healthy`` (runs, robots); None where every class is ``explained`` (the rule alone)."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.preprocessing import StandardScaler

    unexplained = [c for c in classes if c not in explained]
    if not unexplained:
        return None
    if not explained:
        raise QbotLabError("no class is explained by its own operators: the residual rule cannot decide")
    x = np.stack([residual_pattern(s, h) for s, h in zip(np.asarray(scores, float), np.asarray(healthy, float))])
    y = np.array([label if label in unexplained else "" for label in labels])
    scaler = StandardScaler().fit(x)
    regression = LogisticRegression(max_iter=5000).fit(scaler.transform(x), y)
    coef, intercept = regression.coef_.astype(float), regression.intercept_.astype(float)
    if len(regression.classes_) == 2:  # a binary regression's one row is the second output's against the first's
        coef, intercept = np.vstack([np.zeros_like(coef), coef]), np.r_[0.0, intercept]
    return PatternDecision(tuple(classes), tuple(c for c in classes if c in explained),
                           tuple(str(c) for c in regression.classes_), scaler.mean_,
                           np.where(scaler.scale_ > 0, scaler.scale_, 1.0), coef, intercept)


def label_of(classifier: Any, evidence: Any) -> str:
    """A run's class by ``classifier``'s decision from its ``evidence`` (the classifier's ``evidence(run)``: mean
    class norms and relative healthy norms): its pattern decision (``pattern_``) where it has one, else the class
    of lowest mean norm."""
    decision = getattr(classifier, "pattern_", None)
    return decide(evidence.scores, classifier.classes_) if decision is None else \
        decision.decide(evidence.scores, evidence.healthy)


def pick(decision: PatternDecision | None, scores: np.ndarray, healthy: np.ndarray) -> np.ndarray:
    """Per column, the decided class (index) from class norms ``scores`` (classes, N) and relative healthy norms
    ``healthy`` (robots, N): ``decision``'s, or the lowest norm's where there is none."""
    return np.argmin(scores, axis=0) if decision is None else decision.indices(scores, healthy)
