"""Adding what was flagged: the zoo runs a model answered ``unknown`` in ``qbot-lab open-set``, labelled with their
class, go through add-class one class after the other; the extended model is then scored on fresh held-out runs of
every class (the old and the added) on the open set's scoring tier.

    python benchmarks/zoo_add_class.py --open-set open --model model --train data/d0 --out added \\
        [--classes random_speed,torque] [--row commissioned] [--method dagger] [--per-class 40] [--seed 0]

Writes ``added/zoo_add_class.json`` (per class and method: correct / runs, and the flagged runs used) and prints
the table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import make_executor
from qbot_lab.diagnosis.models import evaluate_model, load_model
from qbot_lab.diagnosis.training.add_class import add_class
from qbot_lab.diagnosis.training.config import load_training_config
from qbot_lab.runs import write_bytes
from qbot_lab.sim.config import lab_tier


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--open-set", type=Path, required=True, help="a qbot-lab open-set folder")
    parser.add_argument("--model", type=Path, required=True, help="the model it scored")
    parser.add_argument("--train", type=Path, required=True, help="the model's D0 (the old classes' runs)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--classes", default="random_speed,torque")
    parser.add_argument("--row", default="commissioned", help="the open set's row whose flags are used")
    parser.add_argument("--method", default="dagger", help="the method whose flags are used")
    parser.add_argument("--per-class", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    result = json.loads((args.open_set / "open_set.json").read_text())
    zoo = {run.meta["seed"]: run for run in Dataset(args.open_set / "data" / "zoo")}
    settings = load_training_config("add_class")
    d0 = list(Dataset(args.train))
    old = [d0[i] for i in sorted(np.random.default_rng(settings.seed).permutation(len(d0))[:60])]  # as add-class
    model, used = args.model, {}
    for label in args.classes.split(","):
        flagged = result["rows"][args.row][args.method]["zoo"][label]["flagged"]
        new = [zoo[seed] for seed in flagged]
        used[label] = len(new)
        print(f"adding {label}: {len(new)} flagged runs")
        add_class(model, new, old, load_model(model).config, args.out / label, settings, progress=print)
        model, old = args.out / label, [*old, *new]  # the next class's old runs include this one's
    trained = load_model(model)
    scored = lab_tier(trained.config, result["tier"]["lab_scale"])
    held_out = args.out / "held_out"
    generate(held_out, DatasetSpec(scored, classes=tuple(trained.classes_), per_class=args.per_class,
                                   seed=args.seed + 21), make_executor("process", args.workers))
    scores = evaluate_model(model, list(Dataset(held_out)))["methods"]
    summary = {"flagged_used": used, "classes": trained.classes_, "lab_scale": result["tier"]["lab_scale"],
               "methods": {key: {c: m["per_class"][c] for c in trained.classes_} | {"accuracy": m["accuracy"]}
                           for key, m in scores.items()}}
    write_bytes(args.out / "zoo_add_class.json", json.dumps(summary, indent=1).encode())
    for key, m in summary["methods"].items():
        print(f"{key:<26}", "  ".join(f"{c} {m[c]['correct']}/{m[c]['total']}" for c in trained.classes_),
              f"  accuracy {m['accuracy']:.1%}")


if __name__ == "__main__":
    main()
