"""Whether the online novices keep their expert's robustness: the robustness suite, over several training seeds.

Each training seed gets its own reproduction (``DIR/seed_S``, :func:`qbot_lab.study.reproduce.reproduce` at the
quick scale with the training settings asked for: D0, the main and the lab-rollout models, Table 2
under both protocols). Every seed's models are then scored on the same held-out points beyond the lab tier:

- ``lab.scale``: every lab departure multiplied (1: the lab tier);
- ``fault.scale``: the motor-noise and FDI amplitudes multiplied, on the lab tier (the delay class unchanged);
- ``channel.scale``: the radio's isolated losses and bad spells made that many times likelier, on the lab tier.

Four methods each: the extended expert, the main model's D0 and DAgger novices, and the lab-rollout
model's DAgger novice. The headline is, per point, the DAgger novice's accuracy minus its own expert's and minus
its own D0 novice's, the mean and the worst over the seeds. The folder::

    DIR/robustness.json   what was asked, the points, per seed and point every method's per-class k/n, each
                          seed's Table 2 (every method's accuracy, both protocols), and the summary (mean, range,
                          gaps; Table 2 over the seeds)
    DIR/robustness.png    accuracy along each axis (mean line, seeds' range shaded) over the gaps
    DIR/points/NN/        each point's held-out runs (points where two axes meet, such as the lab tier, once)
    DIR/seed_S/           each seed's reproduction

``robustness.json`` is rewritten after each seed's point; run again, the same command keeps finished work.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from qbot_lab.config import check_non_negative, to_mapping
from qbot_lab.errors import QbotLabError
from qbot_lab.folders import as_json, claim_folder
from qbot_lab.runs import write_bytes

__all__ = ["SUITE", "METHODS", "RobustnessError", "robustness", "check_suite", "format_robustness",
           "plot_robustness"]

#: The suite's axes and their values (the lab tier is 1 on each).
SUITE = {"lab.scale": (1.0, 1.5, 2.0), "fault.scale": (1.0, 0.5, 0.25), "channel.scale": (1.0, 5.0, 10.0)}
#: The methods scored: their name, and the model folder and classifier of each seed's reproduction they are.
METHODS = {"transmissibility_extended": ("model", "transmissibility_extended"), "novice_d0": ("model", "novice_d0"),
           "dagger": ("model", "dagger"), "dagger_lab": ("model_lab", "dagger")}
#: The headline gaps: name, and the two methods subtracted.
GAPS = {"dagger_minus_expert": ("dagger", "transmissibility_extended"), "dagger_minus_d0": ("dagger", "novice_d0"),
        "dagger_lab_minus_expert": ("dagger_lab", "transmissibility_extended")}
NAMES = {"transmissibility_extended": "extended expert", "novice_d0": "D0 novice", "dagger": "DAgger novice",
         "dagger_lab": "DAgger novice, lab rollouts", "novice_d0_lab": "D0 novice of the lab-rollout model"}
_FILE = "robustness.json"


class RobustnessError(QbotLabError):
    """A robustness request or folder that cannot be used as asked."""


def check_suite(suite: dict[str, Sequence[float]]) -> dict[str, tuple[float, ...]]:
    """The suite's axes with their values checked: known axes, at least one value each, none negative or NaN."""
    checked = {}
    for axis, values in suite.items():
        if axis not in SUITE:
            raise RobustnessError(f"unknown suite axis {axis!r}; known: {', '.join(SUITE)}")
        if not values:
            raise RobustnessError(f"{axis} needs at least one value")
        for value in values:
            check_non_negative(axis, value)
        checked[axis] = tuple(float(v) for v in values)
    return checked


def _points(suite: dict[str, tuple[float, ...]]) -> tuple[list, dict[str, list[int]]]:
    """The distinct configurations of the suite, and for each axis the point index of each of its values."""
    from qbot_lab.sim.config import ExperimentConfig, lab_tier
    from qbot_lab.study.axes import get_axis

    design = ExperimentConfig()
    configs, keys, where = [], [], {}
    for axis, values in suite.items():
        where[axis] = []
        for value in values:
            config = lab_tier(design, value) if axis == "lab.scale" else get_axis(axis).apply(lab_tier(design), value)
            key = json.dumps(to_mapping(config), sort_keys=True)
            if key not in keys:
                keys.append(key)
                configs.append(config)
            where[axis].append(keys.index(key))
    return configs, where


def robustness(out: Path, seeds: Sequence[int], scale=None, per_class: int = 20, seed: int = 0,
               workers: int = 1, suite: dict[str, Sequence[float]] | None = None, lab_rollouts: bool = True,
               reuse: Path | None = None, say: Callable[[str], None] | None = None,
               progress: Callable[[str, int, int], None] | None = None) -> dict[str, Any]:
    """Run (or finish) the robustness suite in ``out``; returns ``robustness.json``'s content.

    ``seeds``: the training seeds (each one's D0, weights and rollouts); ``scale``: every seed's reproduction's
    sizes and training (:class:`~qbot_lab.study.reproduce.Scale`; default: the quick scale); ``per_class``: held-out
    runs per class and point, from dataset seeds derived from ``seed`` and checked disjoint from every seed's D0;
    ``suite``: the axes and values (default :data:`SUITE`); without ``lab_rollouts`` no lab-rollout model is
    trained or scored (a cause measured on the main model alone costs half the training); ``reuse``:
    another suite's folder whose points' and seeds' datasets, where the same, are linked instead of simulated."""
    from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
    from qbot_lab.data.executors import make_executor
    from qbot_lab.sim.config import ExperimentConfig
    from qbot_lab.study.reproduce import reproduce
    from qbot_lab.study.reproduce import scale as named
    from qbot_lab.study.reproduce import scale_defaults
    from qbot_lab.study.sweep import dataset_seed

    out, say = Path(out), say or (lambda text: None)
    if not seeds:
        raise RobustnessError("the suite needs at least one training seed")
    suite = check_suite(dict(suite or SUITE))
    scale = scale if scale is not None else named("quick")
    configs, where = _points(suite)
    specs = [DatasetSpec(c, per_class=per_class, seed=dataset_seed(seed, i)) for i, c in enumerate(configs)]
    trained = {p.seed for s in seeds for p in DatasetSpec(ExperimentConfig(), per_class=scale.train_per_class,
                                                          seed=s).plan()}  # every seed's D0
    for i, spec in enumerate(specs):
        if {p.seed for p in spec.plan()} & trained:
            raise RobustnessError(f"point {i}'s held-out runs share seeds with a training seed's D0; choose another "
                                  "--seed")
    methods = [m for m in METHODS if lab_rollouts or METHODS[m][0] == "model"]
    asked = as_json({"seeds": list(seeds), "scale": asdict(scale), "per_class": per_class, "seed": seed,
                     "suite": {k: list(v) for k, v in suite.items()}, "methods": methods})
    saved = claim_folder(out, _FILE, asked, "robustness suite", RobustnessError,
                         differs="other seeds, training, points or sizes", defaults=scale_defaults())
    state = {"scores": {}, "table2": {}} if saved is None else {"scores": saved["scores"], "table2": saved["table2"]}
    _save(out, asked, state, where, specs)  # the folder is the suite's from now on: an interrupted first point resumes
    start = time.perf_counter()
    runs = []
    for i, spec in enumerate(specs):
        folder = out / "points" / f"{i:02d}"
        generate(folder, spec, make_executor("process", workers),
                 progress=(lambda done, total, i=i: progress(f"point {i} data", done, total)) if progress else None,
                 reuse=Path(reuse) / "points" / f"{i:02d}" if reuse else None)
        runs.append(list(Dataset(folder)))
    for s in seeds:
        key = str(s)
        if len(state["scores"].get(key, [])) == len(configs):
            say(f"[seed {s}] finished earlier: kept")
            continue
        say(f"[seed {s}] reproduction")
        results = reproduce(out / f"seed_{s}", scale, seed=s, workers=workers, lab_rollouts=lab_rollouts,
                            say=lambda text, s=s: say(f"  [seed {s}] {text}"), progress=progress,
                            datasets_from=Path(reuse) / f"seed_{s}" if reuse else None)
        state["table2"][key] = _table2(results)
        models = _load_models(out / f"seed_{s}", methods)
        scores = state["scores"].setdefault(key, [])
        for i in range(len(scores), len(configs)):
            scores.append(_score(models, methods, runs[i]))
            say(f"[seed {s}] point {i}: " + ", ".join(f"{NAMES[m]} {100 * v['accuracy']:.1f} %"
                                                      for m, v in scores[-1].items()))
            _save(out, asked, state, where, specs)
    result = _save(out, asked, state, where, specs)
    result["wall_s"] = time.perf_counter() - start
    plot_robustness(result, out / "robustness.png")
    return result


def _table2(results: dict[str, Any]) -> dict[str, dict[str, float]]:
    """A reproduction's Table 2 accuracies, per protocol: every method's, and the lab-rollout model's novices
    (``novice_d0_lab``, ``dagger_lab``) where it was trained."""
    table = {}
    for name, entry in results["protocols"].items():
        table[name] = {m: v["accuracy"] for m, v in entry["methods"].items()}
        for key, method in (("novice_d0_lab", "novice_d0"), ("dagger_lab", "dagger")):
            if "dagger_lab" in entry:
                table[name][key] = entry["dagger_lab"][method]["accuracy"]
    return table


def _load_models(folder: Path, methods: Sequence[str]) -> dict[str, Any]:
    from qbot_lab.diagnosis.models import load_model

    return {name: load_model(folder / name) for name in {METHODS[m][0] for m in methods}}


def _score(models: dict[str, Any], methods: Sequence[str], runs: Sequence) -> dict[str, Any]:
    """The suite's ``methods``' per-class k/n and accuracy on ``runs``."""
    from qbot_lab.diagnosis.scoring import score

    truth = [run.label for run in runs]
    scored = {}
    for method in methods:
        folder, key = METHODS[method]
        model = models[folder]
        predicted = model[key].predict(runs)
        result = score(truth, predicted, model.classes_)
        scored[method] = {"accuracy": result["accuracy"],
                          "per_class": {c: [v["correct"], v["total"]] for c, v in result["per_class"].items()}}
    return scored


def _spread(values: Sequence[float]) -> dict[str, float]:
    return {"mean": sum(values) / len(values), "min": min(values), "max": max(values)}


def _save(out: Path, asked: dict[str, Any], state: dict[str, Any], where: dict[str, list[int]],
          specs: Sequence) -> dict[str, Any]:
    """``robustness.json`` from the seeds and points finished so far (``complete`` once all are)."""
    scores = state["scores"]
    done = [s for s in map(str, asked["seeds"]) if len(scores.get(s, [])) == len(specs)]
    summary: dict[str, Any] = {}
    if done:
        for axis, indices in where.items():
            block: dict[str, Any] = {"values": asked["suite"][axis], "methods": {}, "gaps": {}}
            for method in asked["methods"]:
                per_seed = [[scores[s][i][method]["accuracy"] for s in done] for i in indices]
                block["methods"][method] = {k: [_spread(p)[k] for p in per_seed] for k in ("mean", "min", "max")}
            for gap, (a, b) in ((g, pair) for g, pair in GAPS.items() if set(pair) <= set(asked["methods"])):
                per_seed = [[scores[s][i][a]["accuracy"] - scores[s][i][b]["accuracy"] for s in done]
                            for i in indices]
                block["gaps"][gap] = {"mean": [_spread(p)["mean"] for p in per_seed],
                                      "worst": [_spread(p)["min"] for p in per_seed]}
            summary[axis] = block
    tables = {}
    for s in done:
        for protocol, accuracies in state["table2"].get(s, {}).items():
            for method, accuracy in accuracies.items():
                tables.setdefault(protocol, {}).setdefault(method, []).append(accuracy)
    result = {"schema_version": 1, "kind": "qbot_lab.robustness", "asked": asked, "seeds_done": [int(s) for s in done],
              "complete": len(done) == len(asked["seeds"]),
              "points": [{"dataset": f"points/{i:02d}", "dataset_seed": spec.seed,
                          "runs": spec.per_class * len(spec.classes),
                          "at": [f"{axis} = {v:g}" for axis, indices in where.items()
                                 for v, j in zip(asked["suite"][axis], indices) if j == i]}
                         for i, spec in enumerate(specs)],
              "where": where, "scores": scores, "table2": state["table2"], "summary": summary,
              "table2_summary": {p: {m: _spread(v) for m, v in methods.items()} for p, methods in tables.items()}}
    write_bytes(out / _FILE, json.dumps(result, indent=1).encode())
    return result


def format_robustness(result: dict[str, Any], markdown: bool = False) -> str:
    """The summary as text (or Markdown tables): per axis, each method's mean accuracy [seeds' range] per value,
    then the gaps (mean / worst seed, in points), then Table 2 over the seeds."""
    from qbot_lab.diagnosis.scoring import format_table
    from qbot_lab.study.table2 import NAMES as TABLE2_NAMES

    def pct(x):
        return f"{100 * x:.1f}"

    seeds = len(result["seeds_done"])
    parts = [f"robustness suite, {seeds} training seed(s) (accuracy %, mean [range]; gaps in points, mean / worst)"]
    for axis, block in result["summary"].items():
        head = [axis, *(f"{v:g}" for v in block["values"])]
        rows = [[NAMES[m], *(f"{pct(a)} [{pct(lo)}-{pct(hi)}]" for a, lo, hi in zip(s["mean"], s["min"], s["max"]))]
                for m, s in block["methods"].items()]
        rows += [[gap.replace("_", " "), *(f"{100 * a:+.1f} / {100 * w:+.1f}" for a, w in zip(g["mean"], g["worst"]))]
                 for gap, g in block["gaps"].items()]
        parts += ["", format_table(head, rows, markdown=markdown, rule=True)]
    for protocol, methods in result["table2_summary"].items():
        rows = [[NAMES.get(m, TABLE2_NAMES.get(m, m)), pct(s["mean"]), f"{pct(s['min'])}-{pct(s['max'])}"]
                for m, s in methods.items()]
        parts += ["", format_table([f"Table 2, {protocol}", "mean", "range"], rows, markdown=markdown, rule=True)]
    return "\n".join(parts)


def plot_robustness(result: dict[str, Any], path: Path) -> None:
    """One column per axis: accuracy (mean line, the seeds' range shaded) over the headline gaps (mean solid,
    worst seed dashed; the targets' -2, -5 and -1 points dotted)."""
    import numpy as np

    from qbot_lab.figures import pyplot, save_png

    if not result["summary"]:
        return
    plt = pyplot()
    axes_names = list(result["summary"])
    fig, axes = plt.subplots(2, len(axes_names), figsize=(4.6 * len(axes_names), 7.5), squeeze=False)
    colours = {"transmissibility_extended": "k", "novice_d0": "tab:orange", "dagger": "tab:blue",
               "dagger_lab": "tab:green"}
    for j, axis in enumerate(axes_names):
        block = result["summary"][axis]
        x = np.array(block["values"], dtype=float)
        top, bottom = axes[0, j], axes[1, j]
        for method, s in block["methods"].items():
            top.plot(x, 100 * np.array(s["mean"]), marker="o", color=colours[method], label=NAMES[method])
            top.fill_between(x, 100 * np.array(s["min"]), 100 * np.array(s["max"]), color=colours[method],
                             alpha=0.12)
        top.set(title=axis, ylabel="held-out runs correct (%)", ylim=(min(50, top.get_ylim()[0]), 101))
        for gap, colour in (("dagger_minus_expert", "tab:blue"), ("dagger_minus_d0", "tab:red")):
            g = block["gaps"][gap]
            bottom.plot(x, 100 * np.array(g["mean"]), marker="o", color=colour, label=f"{gap.replace('_', ' ')} (mean)")
            bottom.plot(x, 100 * np.array(g["worst"]), ls="--", color=colour, label="worst seed")
        for level in (-1, -2, -5):
            bottom.axhline(level, color="0.6", lw=0.8, ls=":")
        bottom.axhline(0, color="0.3", lw=0.8)
        bottom.set(xlabel=axis, ylabel="gap (points)")
        if j == 0:
            top.legend(fontsize=7, loc="lower left")
            bottom.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"robustness suite over {len(result['seeds_done'])} training seed(s)")
    fig.tight_layout()
    save_png(fig, path)
