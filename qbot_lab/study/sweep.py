"""Where each method breaks: every method of Table 2 scored along one difficulty axis (:mod:`qbot_lab.study.axes`).

For each value of the axis, a held-out dataset of ``per_class`` runs per class (dataset seeds of their own,
checked disjoint from the training runs' and from each other) is scored by the model's four methods and the
eight baselines. Two questions can be asked, and ``sweep.json`` says which: ``fixed`` (the model and the
baselines trained once, on ``train``: how far does what was learned carry?) or ``retrain`` (a model and the
baselines trained afresh at each value: how hard is the problem itself?). The folder::

    DIR/sweep.json      axis, values, question, per method accuracy and per-class accuracy per value, runs, times;
                        with a model's calibrated detectors, each class's detection probability per value and
                        the values at which it reaches 50 % and 95 % (``detection``)
    DIR/sweep.png       accuracy against the value, one line per method (the paper's operator dashed); with
                        detectors, a second panel of the DAgger novice's detection probability per class
    DIR/data/NNN/       each value's held-out runs (and, with retrain, DIR/train/NNN and DIR/models/NNN)

``sweep.json`` is rewritten after each value; run again, the same command keeps the finished values.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from qbot_lab.config import to_mapping
from qbot_lab.diagnosis.models import current_keys
from qbot_lab.errors import QbotLabError
from qbot_lab.folders import as_json, claim_folder
from qbot_lab.runs import write_bytes
from qbot_lab.study.axes import Value, get_axis, value_label

__all__ = ["SweepError", "sweep", "plot_sweep", "dataset_seed", "describe_sweep", "describe_ladder", "LADDER",
           "ladder", "reaching"]

#: The standard ladder: four axes, five values each (the design tier's setting among them where it has one).
LADDER = {
    "fault.amplitude": (0.005, 0.01, 0.02, 0.05, 0.1),
    "fault.delay.delay": ((0.1, 0.3), (0.3, 1.0), (1.0, 3.0), (3.0, 6.0), (6.0, 10.0)),
    "channel.loss": (0.0, 0.1, 0.2, 0.4, 0.6),
    "lab.scale": (0.0, 0.5, 1.0, 1.5, 2.0),
}

_FILE = "sweep.json"


class SweepError(QbotLabError):
    """A sweep folder or request that cannot be used as asked."""


def dataset_seed(seed: int, index: int, training: bool = False) -> int:
    """The dataset seed of value ``index``'s held-out runs (or, with ``training``, of its retraining runs)."""
    return seed * 100_003 + 2 * index + 1 + int(training) + 50_000


def _plain(value: Value) -> float | list[float]:
    return list(value) if isinstance(value, tuple) else value


def _labels(values: Sequence) -> list[str]:
    """How the values of a ``sweep.json`` (numbers, or ranges as lists) are written."""
    return [value_label(tuple(v) if isinstance(v, list) else v) for v in values]


def sweep(out: Path, model: Path, train_runs: Sequence, axis: str, values: Sequence[Value], per_class: int,
          seed: int, make_executor: Callable[[], Any], config=None, retrain: bool = False, training=None,
          train_per_class: int = 100, say: Callable[[str], None] | None = None,
          progress: Callable[[str, int, int], None] | None = None, train_executor=None) -> dict[str, Any]:
    """Run (or finish) a sweep; returns ``sweep.json``'s content.

    ``config`` is the configuration the axis moves (default: the model's D0 configuration); ``make_executor()``
    gives a fresh executor for each dataset (as ``qbot-lab dataset`` makes them); ``training`` the settings of
    each retraining (default: the quick preset), whose simulations ``train_executor`` runs where given
    (:func:`~qbot_lab.diagnosis.training.dagger.train`'s ``executor``).
    """
    from qbot_lab.data.dataset import DatasetSpec
    from qbot_lab.diagnosis.models import load_model

    out, say = Path(out), say or (lambda text: None)
    chosen = get_axis(axis)
    loaded = load_model(model)
    classes = list(loaded["dagger"].classes_)
    base = config if config is not None else _model_config(model)
    configs = [chosen.apply(base, value) for value in values]  # every value checked before any work
    specs = [DatasetSpec(c, classes=tuple(classes), per_class=per_class, seed=dataset_seed(seed, i))
             for i, c in enumerate(configs)]
    question = "retrain" if retrain else "fixed"
    if retrain and training is None:
        from qbot_lab.diagnosis.training.config import load_training_config

        training = load_training_config("quick")
    asked = {"axis": axis, "meaning": chosen.meaning, "values": [_plain(v) for v in values], "question": question,
             "per_class": per_class, "seed": seed, "model": str(Path(model).resolve()),
             "config": to_mapping(base), "train_runs": len(train_runs),
             "train_per_class": train_per_class if retrain else None,
             "training": asdict(training) if retrain else None}
    state = _load(out, asked)
    train_seeds = {r.meta["seed"] for r in train_runs}
    _check_disjoint(specs, train_seeds)
    fixed_baselines = None
    for i, (value, spec) in enumerate(zip(values, specs)):
        label = value_label(value)
        if i < len(state["runs"]):
            say(f"[{axis} = {label}] finished earlier: kept")
            continue
        start = time.perf_counter()
        say(f"[{axis} = {label}] {per_class * len(classes)} held-out runs")
        runs = _dataset(out / "data" / f"{i:03d}", spec, make_executor, progress, f"{label} data")
        if retrain:
            train_spec = DatasetSpec(configs[i], classes=tuple(classes), per_class=train_per_class,
                                     seed=dataset_seed(seed, i, training=True))
            value_train = _dataset(out / "train" / f"{i:03d}", train_spec, make_executor, progress,
                                   f"{label} training data")
            model_i, fit_s = _train(out / "models" / f"{i:03d}", value_train, configs[i], training, say,
                                    train_executor)
            baselines, base_s = _fit(value_train, seed)
        else:
            if fixed_baselines is None:
                fixed_baselines = _fit(train_runs, seed)
            model_i, fit_s = Path(model), 0.0
            baselines, base_s = fixed_baselines[0], 0.0
        scored, detection = _score(model_i, baselines, runs, classes)
        state["runs"].append({"value": _plain(value), "label": label, "dataset": f"data/{i:03d}",
                              "runs": len(runs), "dataset_seed": spec.seed, "scores": scored,
                              "detection": detection,
                              "train_s": fit_s, "baseline_fit_s": base_s,
                              "wall_s": time.perf_counter() - start})
        _save(out, state, classes)
        say(f"[{axis} = {label}] " + ", ".join(f"{k} {100 * v['accuracy']:.0f} %" for k, v in scored.items()
                                                 if k in ("transmissibility_extended", "dagger",
                                                          "qd")))
    result = _save(out, state, classes)
    plot_sweep(result, out / "sweep.png")
    return result


def _model_config(model: Path):
    from qbot_lab.data.platforms import config_from_mapping
    from qbot_lab.diagnosis.models import read_expert_file

    saved = read_expert_file(model)
    if saved.get("platform", "qbot") != "qbot":
        raise SweepError(f"{model} is a {saved['platform']} model; sweeps move the QBot testbed's configuration")
    return config_from_mapping(saved["experiment"], "qbot")


def _check_disjoint(specs, train_seeds: set[int]) -> None:
    seen: set[int] = set()
    for i, spec in enumerate(specs):
        seeds = {p.seed for p in spec.plan()}
        if seeds & train_seeds:
            raise SweepError(f"value {i}'s held-out runs share {len(seeds & train_seeds)} seed(s) with the "
                             "training runs; choose another --seed")
        if seeds & seen:
            raise SweepError(f"value {i}'s held-out runs share seeds with another value's; choose another --seed")
        seen |= seeds


def _dataset(folder: Path, spec, make_executor, progress, stage: str) -> list:
    from qbot_lab.data.dataset import Dataset, generate

    generate(folder, spec, make_executor(),
             progress=(lambda done, total: progress(stage, done, total)) if progress else None)
    return list(Dataset(folder))


def _train(folder: Path, runs, config, training, say, executor) -> tuple[Path, float]:
    from qbot_lab.diagnosis.training.dagger import train

    start = time.perf_counter()
    train(runs, config, folder, training, progress=lambda text: say(f"  {text}"), executor=executor)
    return folder, time.perf_counter() - start


def _fit(runs, seed: int) -> tuple[dict, float]:
    from qbot_lab.diagnosis.baselines import fit_baselines

    start = time.perf_counter()
    fitted = fit_baselines(runs, seed)
    return fitted, time.perf_counter() - start


def _score(model: Path, baselines: dict, runs, classes) -> tuple[dict[str, Any], dict[str, Any]]:
    """Every method's scores, and, where the model has calibrated detectors, each detecting method's detections
    (per class) and delays."""
    from qbot_lab.diagnosis.baselines import score_baselines
    from qbot_lab.diagnosis.models import evaluate_model

    evaluated = evaluate_model(model, runs)
    detection = {method: {k: block[k] for k in ("detected", "fault_runs", "detected_by_class", "delay_s")}
                 for method, block in evaluated.get("detection", {}).items()}
    return {**evaluated["methods"], **score_baselines(baselines, runs, classes)["methods"]}, detection


def reaching(values: Sequence, probabilities: Sequence[float], level: float) -> float | str | None:
    """The axis value at which a detection probability first reaches ``level`` (values in the order swept):
    interpolated linearly between two numeric values, the first value's label for ranges, None if never."""
    for i, p in enumerate(probabilities):
        if p >= level:
            if i == 0 or isinstance(values[i], list) or isinstance(values[i - 1], list):
                return values[i] if not isinstance(values[i], list) else _labels([values[i]])[0]
            low, high, p_low = float(values[i - 1]), float(values[i]), probabilities[i - 1]
            return low + (high - low) * (level - p_low) / (p - p_low)
    return None


def _load(out: Path, asked: dict[str, Any]) -> dict[str, Any]:
    saved = claim_folder(out, _FILE, asked, "sweep", SweepError, differs="another axis, values, model or question")
    if saved is None:
        return {"asked": as_json(asked), "runs": []}
    if not isinstance(saved.get("runs"), list):
        raise SweepError(f"{out / _FILE} is unreadable (no runs); choose another --out")
    runs = [{**r, "scores": current_keys(r["scores"])} for r in saved["runs"]]  # sweeps of older versions too
    return {"asked": saved["asked"], "runs": runs}


def _save(out: Path, state: dict[str, Any], classes: Sequence[str]) -> dict[str, Any]:
    """``sweep.json`` from the values finished so far (``complete`` once all are)."""
    asked, runs = state["asked"], state["runs"]
    keys = list(runs[0]["scores"]) if runs else []
    methods = {key: {"accuracy": [r["scores"][key]["accuracy"] for r in runs],
                     "per_class": [{c: r["scores"][key]["per_class"][c]["correct"]
                                    / max(r["scores"][key]["per_class"][c]["total"], 1) for c in classes}
                                   for r in runs]} for key in keys}
    values = asked["values"][: len(runs)]
    result = {"schema_version": 1, "kind": "qbot_lab.sweep", "axis": asked["axis"], "meaning": asked["meaning"],
              "values": values, "question": asked["question"], "classes": list(classes),
              "complete": len(runs) == len(asked["values"]), "methods": methods, "runs": runs, "asked": asked}
    detecting = list(runs[0].get("detection") or {}) if runs else []
    if detecting:  # the model has calibrated detectors: how detectable each class is along the axis
        result["detection"] = {}
        for method in detecting:
            per_class = {c: [r["detection"][method]["detected_by_class"][c][0]
                             / max(r["detection"][method]["detected_by_class"][c][1], 1) for r in runs]
                         for c in classes}
            result["detection"][method] = {
                "probability": per_class,
                "delay_median_s": [r["detection"][method]["delay_s"]["median"] for r in runs],
                "reaches": {c: {"50": reaching(values, p, 0.5), "95": reaching(values, p, 0.95)}
                            for c, p in per_class.items()}}
    write_bytes(out / _FILE, json.dumps(result, indent=1).encode())
    return result


def plot_sweep(result: dict[str, Any], path: Path) -> None:
    """Accuracy against the axis' value, one line per method; the paper's operator dashed."""
    import numpy as np

    from qbot_lab.figures import pyplot, save_png
    from qbot_lab.study.table2 import NAMES

    plt = pyplot()
    values = result["values"]
    ranges = any(isinstance(v, list) for v in values)
    x = np.arange(len(values)) if ranges else np.array(values, dtype=float)
    detection = result.get("detection", {}).get("dagger")
    fig, axes = plt.subplots(1, 2 if detection else 1, figsize=(13 if detection else 8, 4.5), squeeze=False)
    ax = axes[0, 0]
    ours = ("transmissibility_extended", "novice_d0", "dagger")
    colours = plt.get_cmap("tab20").colors
    for i, (key, method) in enumerate(result["methods"].items()):
        if key == "transmissibility":
            style = {"ls": "--", "color": "k", "marker": "o"}
        elif key in ours:
            style = {"lw": 2.4, "marker": "o", "color": colours[2 * i % 20]}
        else:
            style = {"lw": 1.0, "marker": "s", "ms": 4, "color": colours[(2 * i + 1) % 20]}
        ax.plot(x, [100 * a for a in method["accuracy"]], label=NAMES.get(key, key).split(" (")[0], **style)
    logarithmic = not ranges and x.min() > 0 and x.max() >= 20 * x.min()  # values spread over decades
    if ranges:
        ax.set_xticks(x, _labels(values))
    if logarithmic:
        ax.set_xscale("log")
    named = not result["meaning"].startswith("the configuration key")
    ax.set(xlabel=f"{result['axis']}: {result['meaning']}" if named else result["axis"],
           ylabel="held-out runs correct (%)", ylim=(0, 103),
           title=f"accuracy along {result['axis']} ({result['question']} models)")
    ax.legend(fontsize=7, ncol=3, loc="lower left")
    if detection:
        right = axes[0, 1]
        for label, probability in detection["probability"].items():
            right.plot(x, [100 * p for p in probability], marker="o", label=label)
        right.axhline(50, color="0.6", lw=0.8, ls=":")
        right.axhline(95, color="0.6", lw=0.8, ls=":")
        if ranges:
            right.set_xticks(x, _labels(values))
        if logarithmic:
            right.set_xscale("log")
        right.set(xlabel=result["axis"], ylabel="fault runs detected (%)", ylim=(0, 103),
                  title="DAgger novice: detection at the calibrated false-alarm rate")
        right.legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, path)


def describe_sweep(result: dict[str, Any]) -> str:
    """The sweep as a table: one row per method, one column per value (accuracy in %)."""
    from qbot_lab.study.table2 import NAMES

    from qbot_lab.diagnosis.scoring import format_table

    rows = [[NAMES.get(k, k).split(" (")[0], *(f"{100 * a:.1f} %" for a in m["accuracy"])]
            for k, m in current_keys(result["methods"]).items()]
    table = format_table([result["axis"], *_labels(result["values"])], rows, rule=True)
    if "detection" not in result:
        return table

    def at(value):
        return "never" if value is None else value if isinstance(value, str) else f"{value:.3g}"

    rows = [[f"{NAMES.get(m, m).split(' (')[0]}: {c}", *(f"{100 * p:.0f} %" for p in probability),
             at(block["reaches"][c]["50"]), at(block["reaches"][c]["95"])]
            for m, block in result["detection"].items() for c, probability in block["probability"].items()]
    detected = format_table(["detected", *_labels(result["values"]), "50 % at", "95 % at"], rows, rule=True)
    return f"{table}\n\n{detected}"


def describe_ladder(ladder: dict[str, Any]) -> list[str]:
    """One table per axis of a ladder, and its wall time."""
    lines = []
    for result in ladder["axes"].values():
        lines += ["", describe_sweep(result)]
    lines.append(f"\nladder wall time {ladder['wall_s']:.0f} s")
    return lines


def ladder(out: Path, model: Path, train_runs: Sequence, seed: int, make_executor: Callable[[], Any],
           per_class: int = 20, say: Callable[[str], None] | None = None,
           progress: Callable[[str, int, int], None] | None = None) -> dict[str, Any]:
    """The standard ladder (:data:`LADDER`) with a fixed model: one sweep per axis in ``out/<axis>/``."""
    start = time.perf_counter()
    axes = {}
    for i, (axis, values) in enumerate(LADDER.items()):
        axes[axis] = sweep(Path(out) / axis, model, train_runs, axis, values, per_class, seed * 10 + i + 1,
                           make_executor, say=say, progress=progress)
    return {"axes": axes, "wall_s": time.perf_counter() - start, "per_class": per_class}
