"""Scoring classifiers on labelled runs: the per-run decision, per-class k/n, accuracy, confusion matrix, and the
one table layout every printout of results uses."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["score", "score_positions", "decide", "format_table", "per_class_cells", "format_scores"]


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


def score_positions(truth: Sequence[str], members: Sequence[int | None], predicted: Sequence[str],
                    located: Sequence[int | None], classes: Sequence[str]) -> dict[str, Any]:
    """Per true class and member (1-based: the faulty robot, or a faulty link's receiver), the runs, those
    whose class was named (``class_correct``), those located at the member (``located``) and both
    (``site_correct``); runs without a member (healthy, switching) are left out."""
    cells: dict[str, dict[str, dict[str, int]]] = {c: {} for c in classes}
    for t, m, p, found in zip(truth, members, predicted, located):
        if m is None or t not in cells:
            continue
        cell = cells[t].setdefault(str(m), {"total": 0, "class_correct": 0, "located": 0, "site_correct": 0})
        cell["total"] += 1
        cell["class_correct"] += int(p == t)
        cell["located"] += int(found == m)
        cell["site_correct"] += int(p == t and found == m)
    return {"classes": list(classes), "cells": {c: dict(sorted(v.items(), key=lambda kv: int(kv[0])))
                                                for c, v in cells.items()}}


def decide(scores: Sequence[float], classes: Sequence[str]) -> str:
    """A run's decision: the class whose score (mean residual norm, or any lower-is-better score) is lowest."""
    return classes[int(np.argmin(scores))]


def format_table(head: Sequence[str], rows: Sequence[Sequence[str]], markdown: bool = False, rule: bool = False,
                 split: int | None = None) -> str:
    """Rows of cells as text: the first column left-aligned, the others right-aligned, two spaces apart, a dashed
    ``rule`` under the head, ``|`` before column ``split``; or, with ``markdown``, a Markdown table."""
    if markdown:
        return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
                          *("| " + " | ".join(r) + " |" for r in rows)])
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]

    def line(cells: Sequence[str]) -> str:
        text = [c.ljust(widths[0]) if i == 0 else c.rjust(widths[i]) for i, c in enumerate(cells)]
        if split is None:
            return "  ".join(text)
        return "  ".join(text[:split]) + "  |  " + "  ".join(text[split:])

    lines = [line(head), *([("-" * len(line(head)))] if rule else []), *(line(r) for r in rows)]
    return "\n".join(lines)


def per_class_cells(s: dict[str, Any], classes: Sequence[str]) -> list[str]:
    """A method's row cells: per class k/n, then successes and accuracy."""
    return [*(f"{s['per_class'][c]['correct']}/{s['per_class'][c]['total']}" for c in classes),
            f"{s['correct']}/{s['total']}", f"{100 * s['accuracy']:.1f} %"]


def format_scores(rows: dict[str, dict[str, Any]]) -> str:
    """A table in the paper's Table 2 layout (method, per-class k/n, successes, accuracy), then confusions."""
    classes = next(iter(rows.values()))["classes"]
    lines = [format_table(["method", *classes, "successes", "accuracy"],
                          [[method, *per_class_cells(s, classes)] for method, s in rows.items()], rule=True)]
    for method, s in rows.items():
        lines.append(f"\nconfusion, {method} (rows: true class, columns: decided)")
        lines.append(format_table(["", *classes], [[c, *map(str, row)] for c, row in zip(classes, s["confusion"])]))
    return "\n".join(lines)
