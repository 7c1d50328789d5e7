"""Table 2 of the paper: its published figures, and our results laid out the same way beside them."""

from __future__ import annotations

from typing import Any

from qbot_lab.diagnosis.models import current_keys
from qbot_lab.diagnosis.scoring import format_table, per_class_cells

__all__ = ["ROWS", "NAMES", "PAPER", "format_table2", "markdown_table2", "markdown_four_class", "format_dagger_lab",
           "format_positions"]

#: Table 2 method keys, in the order we print them, and their names in the paper (or ours, for rows it lacks).
NAMES = {
    "transmissibility": "Transmissibility (paper operator, offline)",
    "transmissibility_extended": "Transmissibility, extended (offline expert)",
    "novice_d0": "Novice, D0 only (online)",
    "dagger": "Transmissibility-DAgger (online)",
    "q_svm": "Q-SVM", "c_svm": "C-SVM", "qd": "QD", "g_nb": "G-NB", "ce_knn": "CE-KNN", "c_knn": "C-KNN",
    "rf": "RF", "be": "BE",
}
ROWS = tuple(NAMES)

#: The paper's Table 2 (correct runs of 40 per class: actuator disturbance, FDI, delay; accuracy as printed).
PAPER = {
    "dagger": ((37, 40, 38), 95.8),
    "q_svm": ((28, 31, 35), 78.3), "c_svm": ((33, 25, 34), 76.6), "qd": ((38, 37, 28), 85.8),
    "g_nb": ((36, 29, 31), 80.0), "ce_knn": ((29, 34, 33), 80.0), "c_knn": ((25, 32, 31), 73.3),
    "rf": ((33, 29, 31), 77.5), "be": ((26, 27, 19), 60.0),
}
PAPER_CLASSES = ("motor", "fdi", "delay")


def _cells(methods: dict[str, dict[str, Any]], classes: list[str]) -> list[list[str]]:
    rows = []
    for key in ROWS:
        if key not in methods:
            continue
        if key in PAPER and list(classes) == list(PAPER_CLASSES):
            counts, accuracy = PAPER[key]
            paper = [f"{k}/40" for k in counts] + [f"{sum(counts)}/120", f"{accuracy:.1f} %"]
        else:
            paper = ["-"] * (len(classes) + 2)
        rows.append([NAMES[key], *per_class_cells(methods[key], classes), *paper])
    return rows


def _header(classes: list[str]) -> list[str]:
    ours = [*classes, "successes", "accuracy"]
    return ["method", *ours, *(f"paper {c}" for c in ours)]


def format_table2(methods: dict[str, dict[str, Any]]) -> str:
    """Plain text: method, per-class k/n, successes, accuracy, then the paper's same columns."""
    classes = next(iter(methods.values()))["classes"]
    return format_table(_header(classes), _cells(methods, classes), rule=True, split=len(classes) + 3)


def markdown_table2(methods: dict[str, dict[str, Any]]) -> str:
    """The same table as Markdown."""
    classes = next(iter(methods.values()))["classes"]
    return format_table(_header(classes), _cells(methods, classes), markdown=True)


def format_dagger_lab(methods: dict[str, dict[str, Any]], markdown: bool = False) -> str:
    """The novices of the model whose DAgger rollouts came from the lab tier: before and after DAgger."""
    names = {"novice_d0": "Novice, D0 only (lab-rollout model)",
             "dagger": "DAgger novice, rollouts from the lab"}
    methods = current_keys(methods)
    classes = next(iter(methods.values()))["classes"]
    rows = [[names[key], *per_class_cells(m, classes)] for key, m in methods.items()]
    return format_table(["method", *classes, "successes", "accuracy"], rows, markdown=markdown)


def markdown_four_class(methods: dict[str, dict[str, Any]]) -> str:
    """Scores over healthy runs and the faults (``none`` first) as Markdown: method, per-class k/n, successes,
    accuracy, in Table 2's row order."""
    classes = next(iter(methods.values()))["classes"]
    rows = [[NAMES[key], *per_class_cells(methods[key], classes)] for key in ROWS if key in methods]
    return format_table(["method", *classes, "successes", "accuracy"], rows, rule=False, markdown=True)



def format_positions(methods: dict[str, dict[str, Any]], markdown: bool = False) -> str:
    """Per fault class and member, each locating method's runs whose class was named and those located at the
    member (``k/j/n``: class right, located right, runs), in Table 2's row order."""
    keys = [key for key in ROWS if "positions" in methods.get(key, {})]
    if not keys:
        return ""
    cells = {key: methods[key]["positions"]["cells"] for key in keys}
    first = cells[keys[0]]
    rows = [[f"{label}@{member}", *(f"{c[label][member]['class_correct']}/{c[label][member]['located']}/"
                                     f"{c[label][member]['total']}" for c in cells.values())]
            for label in first for member in first[label]]
    return format_table(["class@member", *(NAMES[k].split(" (")[0] for k in keys)], rows, markdown=markdown)
