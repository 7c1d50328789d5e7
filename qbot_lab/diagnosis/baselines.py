"""The paper's eight classic classifiers (Table 2), on run-level features of the same output signals.

The paper does not say what its baselines were fed. A fair practitioner with only the robots' speeds and yaw
rates would summarise each run; :func:`run_features` computes, per run:

* per robot, for forward speed and yaw rate: standard deviation, largest absolute value, and RMS of the
  first difference (how fast the signal moves);
* per follower: the lag (0-4 s) that best aligns its speed with its predecessor's, the RMS difference at that
  lag and at the healthy 0.2 s lag, and the correlation of the two speeds at the best lag;
* per follower: the correlation between its yaw rate and the part of its speed its predecessor does not
  explain (the motor fault's signature, made visible without any model).

That is 28 features for three robots (:func:`feature_count`). Every classifier sees them standardised (a
``StandardScaler`` in a pipeline), with scikit-learn's implementations and fixed random states.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from qbot_lab.data.metrics import best_lag
from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run

__all__ = ["BASELINES", "feature_count", "run_features", "make_baseline", "fit_baselines", "score_baselines",
           "evaluate_baselines"]

#: Table 2 keys and the paper's names.
BASELINES = {"q_svm": "Q-SVM", "c_svm": "C-SVM", "qd": "QD", "g_nb": "G-NB", "ce_knn": "CE-KNN", "c_knn": "C-KNN",
             "rf": "RF", "be": "BE"}

_HEALTHY_LAG = 2  # samples


def feature_count(robots: int) -> int:
    """How many features :func:`run_features` gives a run of ``robots`` robots: 6 per robot, 5 per follower."""
    return 6 * robots + 5 * (robots - 1)


def run_features(run: Run, max_lag: int = 40) -> np.ndarray:
    """The run-level feature vector of a run (see the module docstring)."""
    features = []
    for signals in (run.v, run.yaw_rate):
        for x in signals:
            features += [x.std(), np.abs(x).max(), np.sqrt(np.mean(np.diff(x) ** 2))]
    for i in range(1, run.robots):
        sender, receiver = run.v[i - 1], run.v[i]
        lag = best_lag(sender, receiver, max_lag)
        n = run.samples
        aligned = receiver[lag:] - sender[: n - lag]
        healthy = receiver[_HEALTHY_LAG:] - sender[: n - _HEALTHY_LAG]
        corr = np.corrcoef(receiver[lag:], sender[: n - lag])[0, 1] if np.std(receiver) > 0 else 0.0
        unexplained = np.concatenate([np.zeros(_HEALTHY_LAG), healthy])
        yaw = run.yaw_rate[i]
        yaw_corr = np.corrcoef(yaw, unexplained)[0, 1] if np.std(yaw) > 0 and np.std(unexplained) > 0 else 0.0
        features += [lag * (run.t[1] - run.t[0]), np.sqrt(np.mean(aligned**2)), np.sqrt(np.mean(healthy**2)),
                     np.nan_to_num(corr), np.nan_to_num(yaw_corr)]
    return np.asarray(features)


def make_baseline(key: str, seed: int = 0):
    """An unfitted scikit-learn pipeline (standardisation + classifier) for Table 2 row ``key``."""
    from sklearn.discriminant_analysis import QuadraticDiscriminantAnalysis
    from sklearn.ensemble import AdaBoostClassifier, RandomForestClassifier
    from sklearn.naive_bayes import GaussianNB
    from sklearn.neighbors import KNeighborsClassifier
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC
    from sklearn.tree import DecisionTreeClassifier

    models = {
        "q_svm": lambda: SVC(kernel="poly", degree=2, random_state=seed),
        "c_svm": lambda: SVC(kernel="poly", degree=3, random_state=seed),
        "qd": lambda: QuadraticDiscriminantAnalysis(reg_param=1e-3),  # needs more runs per class than features
        "g_nb": lambda: GaussianNB(),
        "ce_knn": lambda: KNeighborsClassifier(n_neighbors=100, metric="euclidean"),
        "c_knn": lambda: KNeighborsClassifier(n_neighbors=10, metric="minkowski", p=3),
        "rf": lambda: RandomForestClassifier(n_estimators=100, random_state=seed),
        "be": lambda: AdaBoostClassifier(DecisionTreeClassifier(max_depth=2), n_estimators=30, learning_rate=0.1,
                                         random_state=seed),
    }
    if key not in models:
        raise KeyError(f"unknown baseline {key!r}; known: {', '.join(models)}")
    return make_pipeline(StandardScaler(), models[key]())


def fit_baselines(train: Sequence[Run], seed: int = 0) -> dict[str, object]:
    """All eight baselines fitted on the training runs' features. CE-KNN's k is capped at the training size."""
    x = np.stack([run_features(run) for run in train])
    y = np.array([run.label for run in train])
    labels, counts = np.unique(y, return_counts=True)
    if counts.min() <= x.shape[1]:
        raise QbotLabError(f"the baselines need more than {x.shape[1]} training runs per class (one per feature, "
                           f"for QD's covariances); class {str(labels[np.argmin(counts)])!r} has {counts.min()}")
    fitted = {}
    for key in BASELINES:
        model = make_baseline(key, seed)
        if key == "ce_knn":
            model.set_params(kneighborsclassifier__n_neighbors=min(100, len(train)))
        fitted[key] = model.fit(x, y)
    return fitted


def score_baselines(fitted: dict[str, object], test: Sequence[Run], classes: Sequence[str]) -> dict[str, Any]:
    """Fitted baselines scored on ``test``: ``methods`` (per-class k/n, accuracy, confusion) and each run's
    decision (``predicted``)."""
    from qbot_lab.diagnosis.scoring import score

    x = np.stack([run_features(run) for run in test])
    truth = [run.label for run in test]
    methods, predicted = {}, {}
    for key, model in fitted.items():
        predicted[key] = [str(label) for label in model.predict(x)]
        methods[key] = score(truth, predicted[key], classes)
    return {"methods": methods, "predicted": predicted}


def evaluate_baselines(train: Sequence[Run], test: Sequence[Run], classes: Sequence[str],
                       seed: int = 0) -> dict[str, Any]:
    """Fit the eight on ``train`` and score them on ``test``: ``methods`` (per-class k/n, accuracy, confusion),
    each run's decision (``predicted``) and the fit and classify times (s)."""
    import time

    start = time.perf_counter()
    fitted = fit_baselines(train, seed)
    fit_s = time.perf_counter() - start
    scored = score_baselines(fitted, test, classes)
    return {**scored, "fit_s": fit_s, "classify_s": time.perf_counter() - start - fit_s}
