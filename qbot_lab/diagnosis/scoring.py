"""Scoring classifiers on labelled runs: per-class k/n, accuracy, confusion matrix, and their printout."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["score", "format_scores"]


def score(truth: Sequence[str], predicted: Sequence[str], classes: Sequence[str]) -> dict[str, Any]:
    """Per-class correct/total, overall accuracy and the confusion matrix (rows: truth, columns: predicted)."""
    if len(truth) != len(predicted):
        raise ValueError(f"{len(truth)} labels but {len(predicted)} predictions")
    index = {c: i for i, c in enumerate(classes)}
    confusion = np.zeros((len(classes), len(classes)), dtype=int)
    for t, p in zip(truth, predicted):
        confusion[index[t], index[p]] += 1
    per_class = {c: {"correct": int(confusion[i, i]), "total": int(confusion[i].sum())} for c, i in index.items()}
    correct = int(np.trace(confusion))
    return {"per_class": per_class, "correct": correct, "total": len(truth),
            "accuracy": correct / len(truth) if truth else float("nan"),
            "classes": list(classes), "confusion": confusion.tolist()}


def format_scores(rows: dict[str, dict[str, Any]]) -> str:
    """A table in the paper's Table 2 layout (method, per-class k/n, successes, accuracy), then confusions."""
    classes = next(iter(rows.values()))["classes"]
    head = f"{'method':<28}" + "".join(f"{c:>10}" for c in classes) + f"{'successes':>12}{'accuracy':>10}"
    lines = [head, "-" * len(head)]
    for method, s in rows.items():
        cells = "".join(f"{s['per_class'][c]['correct']:>5}/{s['per_class'][c]['total']:<4}" for c in classes)
        lines.append(f"{method:<28}{cells}{s['correct']:>7}/{s['total']:<4}{100 * s['accuracy']:>9.1f}%")
    for method, s in rows.items():
        lines.append(f"\nconfusion, {method} (rows: true class, columns: decided)")
        lines.append(" " * 10 + "".join(f"{c:>8}" for c in classes))
        for c, row in zip(classes, s["confusion"]):
            lines.append(f"{c:>10}" + "".join(f"{n:>8}" for n in row))
    return "\n".join(lines)
