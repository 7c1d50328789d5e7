"""The figures of a Table 2 reproduction (paper Figs. 8, 9, 11, 12, and confusion matrices), as PNG.

Fig. 10 (the switching run) is :func:`qbot_lab.study.switching.plot_switching`; DAgger's progress is the model
folder's ``dagger.png``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.diagnosis.expert.classifier import fault_target
from qbot_lab.diagnosis.models import METHODS
from qbot_lab.diagnosis.novice.causal import Novice
from qbot_lab.diagnosis.operators.fir import shift, signal
from qbot_lab.figures import pyplot, save_png
from qbot_lab.runs import Run
from qbot_lab.study.table2 import NAMES, PAPER, PAPER_CLASSES, ROWS

__all__ = ["plot_estimates", "plot_mean_norms", "plot_per_class", "plot_confusions", "plot_transfer",
           "plot_positions"]


def plot_estimates(novice: Novice, runs: Sequence[Run], path: Path, title: str) -> None:
    """Figs. 8 and 9: per run (one of each class), the faulty robot's measured speed and the novice's online
    estimate of it under every class hypothesis at that robot."""
    plt = pyplot()
    fig, axes = plt.subplots(len(runs), 1, figsize=(9, 2.4 * len(runs)), sharex=True, squeeze=False)
    for ax, run in zip(axes[:, 0], runs):
        target = fault_target(run)
        estimates = novice.estimates(run)
        output = f"v{target}"
        ax.plot(run.t, signal(run, output), color="k", lw=1.4, label=f"measured {output}")
        for label in novice.classes_:
            for spec, estimate in zip(novice.specs, estimates):
                if spec.site == (label, target) and spec.output == output:
                    shown, legend = _realigned(spec, signal(run, output), estimate, run.t[1] - run.t[0])
                    ax.plot(run.t, shown, lw=0.9, label=legend)
        ax.set(ylabel="speed (m/s)", title=f"{run.label} fault at {run.meta['fault']['location']}")
        ax.legend(loc="upper right", fontsize=7, ncol=4)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    save_png(fig, path)


def _realigned(spec, z: np.ndarray, estimate: np.ndarray, dt: float) -> tuple[np.ndarray, str]:
    """A network's estimate as its norm reads it, and its legend: a delay-aware network's delayed by the lag
    that fits the whole run best."""
    if spec.lags is None:
        return estimate, f"{spec.label} network"
    lag = min(range(spec.lags[0], spec.lags[1] + 1), key=lambda lag: np.mean((z - shift(estimate, lag)) ** 2))
    return shift(estimate, lag), f"{spec.label} network, {lag * dt:.1f} s later"


def plot_mean_norms(classes: Sequence[str], truth: Sequence[str], run_scores: dict[str, list], path: Path) -> None:
    """Fig. 11 analogue: per residual-based method, the mean over the held-out runs of each class of every
    hypothesis' run-averaged residual norm (the lowest bar of a group is that method's typical decision)."""
    plt = pyplot()
    methods = [m for m in METHODS if m in run_scores]
    fig, axes = plt.subplots(1, len(methods), figsize=(3.4 * len(methods), 3.4), squeeze=False)
    truth = np.array(truth)
    width = 0.8 / len(classes)
    for ax, method in zip(axes[0], methods):
        scores = np.array(run_scores[method])
        for j, hypothesis in enumerate(classes):
            means = [scores[truth == c, j].mean() for c in classes]
            ax.bar(np.arange(len(classes)) + (j - (len(classes) - 1) / 2) * width, means, width,
                   label=f"{hypothesis} hypothesis")
        ax.set_xticks(range(len(classes)), [f"true {c}" for c in classes], fontsize=8)
        ax.set(title=NAMES[method].split(" (")[0], ylabel="mean residual norm (m/s)", yscale="log")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, path)


def plot_per_class(methods: dict[str, dict[str, Any]], path: Path) -> None:
    """Fig. 12 analogue: per class, the share of held-out runs each Table 2 method classifies correctly, with
    the paper's figure (black tick) where it reports one. Our baselines output classes, not signal estimates,
    so the comparison is in accuracy, not residual norm."""
    plt = pyplot()
    keys = [k for k in ROWS if k in methods]
    classes = methods[keys[0]]["classes"]
    fig, ax = plt.subplots(figsize=(11, 3.8))
    width = 0.8 / len(classes)
    for j, c in enumerate(classes):
        x = np.arange(len(keys)) + (j - (len(classes) - 1) / 2) * width
        ours = [methods[k]["per_class"][c]["correct"] / methods[k]["per_class"][c]["total"] for k in keys]
        ax.bar(x, ours, width, label=c)
        if c in PAPER_CLASSES:
            paper = [PAPER[k][0][PAPER_CLASSES.index(c)] / 40 if k in PAPER else np.nan for k in keys]
            ax.scatter(x, paper, marker="_", s=120, color="k", zorder=3,
                       label="paper" if j == 0 else None)
    ax.set_xticks(range(len(keys)), [NAMES[k].split(" (")[0].replace(", ", ",\n") for k in keys], fontsize=7,
                  rotation=30, ha="right")
    ax.set(ylabel="runs classified correctly", ylim=(0, 1.2), title="per-class accuracy on the held-out runs")
    ax.legend(fontsize=8, ncol=4, loc="upper left")
    fig.tight_layout()
    save_png(fig, path)


def plot_confusions(methods: dict[str, dict[str, Any]], path: Path) -> None:
    """Every method's confusion matrix (rows: true class, columns: decided), in a grid."""
    plt = pyplot()
    keys = [k for k in ROWS if k in methods]
    cols = 4
    rows = -(-len(keys) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 2.9 * rows), squeeze=False)
    for ax in axes.flat[len(keys):]:
        ax.axis("off")
    for ax, key in zip(axes.flat, keys):
        s = methods[key]
        matrix = np.array(s["confusion"])
        ax.imshow(matrix, cmap="Blues", vmin=0, vmax=max(1, matrix.sum(axis=1).max()))
        for (i, j), n in np.ndenumerate(matrix):
            ax.text(j, i, str(n), ha="center", va="center", fontsize=8,
                    color="white" if n > matrix.max() / 2 else "black")
        ticks = range(len(s["classes"]))
        ax.set_xticks(ticks, s["classes"], fontsize=7)
        ax.set_yticks(ticks, s["classes"], fontsize=7)
        ax.set_title(f"{NAMES[key].split(' (')[0]}\n{100 * s['accuracy']:.1f} %", fontsize=8)
    fig.tight_layout()
    save_png(fig, path)


def plot_transfer(protocols: dict[str, dict[str, Any]], path: Path) -> None:
    """What the transfer costs: each method's accuracy under each protocol (``same``: scored on the design tier
    it was trained on; ``paper``: on the lab tier), with the paper's figure where it has one."""
    plt = pyplot()
    keys = [k for k in ROWS if all(k in methods for methods in protocols.values())]
    fig, ax = plt.subplots(figsize=(10, 4))
    names = sorted(protocols, key=lambda n: n != "same")
    width = 0.8 / (len(names) + 1)
    x = np.arange(len(keys))
    for j, name in enumerate(names):
        ax.bar(x + (j - len(names) / 2) * width, [100 * protocols[name][k]["accuracy"] for k in keys], width,
               label=f"{name} protocol")
    paper = [PAPER[k][1] if k in PAPER else np.nan for k in keys]
    ax.bar(x + (len(names) - len(names) / 2) * width, paper, width, color="0.6", label="paper (real robots)")
    ax.set_xticks(x, [NAMES[k].split(" (")[0] for k in keys], rotation=35, ha="right", fontsize=8)
    ax.set(ylabel="held-out runs correct (%)", ylim=(0, 118), title="Table 2 under both protocols")
    ax.legend(fontsize=8, loc="upper center", ncol=len(names) + 1)
    fig.tight_layout()
    save_png(fig, path)


def plot_positions(methods: dict[str, dict[str, Any]], path: Path) -> None:
    """Heat maps, fault class by member, of each locating method's class accuracy and localisation accuracy
    (runs with the class named; runs located at the member)."""
    plt = pyplot()
    keys = [k for k in ROWS if "positions" in methods.get(k, {})]
    widest = max(len(c) for k in keys for c in methods[k]["positions"]["cells"].values())  # members
    fig, axes = plt.subplots(2, len(keys), figsize=(max(6.0, 1.5 + 0.55 * widest * len(keys)), 5.0), squeeze=False)
    for col, key in enumerate(keys):
        cells = methods[key]["positions"]["cells"]
        labels = list(cells)
        members = sorted({int(m) for c in cells.values() for m in c})
        for row, (field, what) in enumerate((("class_correct", "class"), ("located", "located"))):
            grid = np.full((len(labels), len(members)), np.nan)
            for i, label in enumerate(labels):
                for j, member in enumerate(members):
                    cell = cells[label].get(str(member))
                    if cell and cell["total"]:
                        grid[i, j] = cell[field] / cell["total"]
            ax = axes[row, col]
            ax.imshow(grid, cmap="RdYlGn", vmin=0.5, vmax=1.0, aspect="auto")
            for (i, j), value in np.ndenumerate(grid):
                if np.isfinite(value):
                    ax.text(j, i, f"{100 * value:.0f}", ha="center", va="center", fontsize=7)
            ax.set_xticks(range(len(members)), members, fontsize=7)
            ax.set_yticks(range(len(labels)), labels, fontsize=7)
            ax.set_xlabel("member" if row else "", fontsize=7)
            ax.set_title(f"{NAMES[key].split(' (')[0]}: {what} %", fontsize=8)
    fig.suptitle("per fault class and member (the faulty robot, or a faulty link's receiver)", fontsize=9)
    fig.tight_layout()
    save_png(fig, path)

