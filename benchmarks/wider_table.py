"""The wider table: a classifier trained from scratch on the paper's three classes and zoo classes, scored with
every method of Table 2 under both protocols (trained on the design tier; scored on fresh design-tier runs,
``same``, and on lab-tier runs, ``paper``), over several seed sets.

    python benchmarks/wider_table.py --classes motor,fdi,delay,random_speed,torque --seeds 0,1,2 --out wide \\
        [--training quick] [--workers 2] [--refit-decisions]

Per seed set S, as a quick reproduction: D0 of ``--train-per-class`` runs per class of seed S, held-out sets of
``--test-per-class`` per class of seeds S + 1 (design tier) and S + 2 (lab tier), the ``--training`` preset with
seed S, the eight baselines fitted on D0. Each seed set's folder keeps its data, model and ``scores.json``, so a
second call resumes; ``wide/wider_table.json`` and ``wider_table.md`` hold the mean [range] per method and class.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import make_executor
from qbot_lab.diagnosis.baselines import fit_baselines, score_baselines
from qbot_lab.diagnosis.models import evaluate_model
from qbot_lab.diagnosis.training.config import load_training_config
from qbot_lab.diagnosis.training.dagger import train
from qbot_lab.diagnosis.training.decisions import fit_pattern_decisions
from qbot_lab.diagnosis.training.rollouts import rollouts
from qbot_lab.runs import write_bytes
from qbot_lab.sim.config import ExperimentConfig, lab_tier

PROTOCOLS = {"same": "test", "paper": "lab"}


def seed_set(out: Path, classes: tuple[str, ...], seed: int, args: argparse.Namespace) -> dict:
    """One seed set's scores (resumed from ``out/scores.json`` where it is there; with ``--refit-decisions``, a
    model trained before the pattern decision gets its decisions fitted and is scored again)."""
    config = ExperimentConfig()
    settings = dataclasses.replace(load_training_config(args.training), seed=seed)
    if args.refit_decisions and (out / "model" / "dagger.pt").exists():
        # the decisions as train fits them: on the training's validation runs
        validation = rollouts(config, classes, settings.validation_per_class * len(classes), seed, 999,
                              threads=args.workers)
        fit_pattern_decisions(out / "model", validation, print)
        (out / "scores.json").unlink(missing_ok=True)
    if (out / "scores.json").exists():
        return json.loads((out / "scores.json").read_text())
    specs = {"train": DatasetSpec(config, classes=classes, per_class=args.train_per_class, seed=seed),
             "test": DatasetSpec(config, classes=classes, per_class=args.test_per_class, seed=seed + 1),
             "lab": DatasetSpec(lab_tier(config), classes=classes, per_class=args.test_per_class, seed=seed + 2)}
    for name, spec in specs.items():
        generate(out / "data" / name, spec, make_executor("process", args.workers))
    d0 = list(Dataset(out / "data" / "train"))
    trained_s = None  # this call's training time (None: the model was trained before)
    if not (out / "model" / "dagger.pt").exists():
        start = time.perf_counter()
        train(d0, config, out / "model", settings, progress=print)
        trained_s = time.perf_counter() - start
    baselines = fit_baselines(d0, seed)
    scores = {"seed": seed, "classes": list(classes), "train_s": trained_s, "protocols": {}}
    for protocol, folder in PROTOCOLS.items():
        runs = list(Dataset(out / "data" / folder))
        ours = evaluate_model(out / "model", runs)
        methods = {**ours["methods"], **score_baselines(baselines, runs, ours["classes"])["methods"]}
        scores["protocols"][protocol] = {key: {"accuracy": m["accuracy"], "per_class": m["per_class"]}
                                         for key, m in methods.items()}
    write_bytes(out / "scores.json", json.dumps(scores, indent=1).encode())
    return scores


def spread(values: list[float]) -> str:
    """``mean [low-high]`` in percent."""
    values = 100 * np.asarray(values)
    return f"{values.mean():.1f} [{values.min():.1f}-{values.max():.1f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--classes", default="motor,fdi,delay,random_speed,torque")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--training", default="quick", help="training preset or TOML file (default quick)")
    parser.add_argument("--train-per-class", type=int, default=100)
    parser.add_argument("--test-per-class", type=int, default=40)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--refit-decisions", action="store_true",
                        help="fit the pattern decisions onto models trained before them, and score again")
    args = parser.parse_args()

    classes = tuple(args.classes.split(","))
    sets = [seed_set(args.out / f"seed_{s}", classes, int(s), args) for s in args.seeds.split(",")]
    methods = list(sets[0]["protocols"]["paper"])
    summary: dict = {"classes": list(classes), "seeds": [s["seed"] for s in sets],
                     "train_s": [s["train_s"] for s in sets], "protocols": {}}
    lines = []
    for protocol in PROTOCOLS:
        rows = {}
        for key in methods:
            cells = [s["protocols"][protocol][key] for s in sets]
            rows[key] = {"accuracy": [c["accuracy"] for c in cells],
                         **{c: [cell["per_class"][c]["correct"] / cell["per_class"][c]["total"] for cell in cells]
                            for c in classes}}
        summary["protocols"][protocol] = rows
        lines += [f"\n{protocol} protocol, mean [range] over seed sets {args.seeds} (%)\n",
                  "| method | accuracy | " + " | ".join(classes) + " |", "|---" * (len(classes) + 2) + "|"]
        lines += [f"| {key} | {spread(r['accuracy'])} | " + " | ".join(spread(r[c]) for c in classes) + " |"
                  for key, r in rows.items()]
    write_bytes(args.out / "wider_table.json", json.dumps(summary, indent=1).encode())
    write_bytes(args.out / "wider_table.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))


if __name__ == "__main__":
    main()
