"""Three-robot novices slid along longer platoons, scored per position on those platoons' lab-tier runs.

    python benchmarks/slide_positions.py --models R0/model R1/model R2/model --study DIR --members 5,10 \\
        --out docs/results/slide_positions.json

Model ``i`` (a ``qbot-lab train`` or ``reproduce`` model folder, trained on three robots) is slid along each N
(:func:`qbot_lab.diagnosis.novice.sliding.slide`, no retraining) and scored on the lab-tier runs of seed ``i`` of
the platoon-size study ``DIR`` (``qbot-lab platoons --out DIR``: ``DIR/N<N>/seed_<i>/data/lab``). Where that
reproduction never wrote them, the runs are simulated into ``DIR/N<N>/seed_<i>/data/lab`` as ``reproduce
--members N --seed i`` would (40 a class, dataset seed i + 2). Prints and writes, per N, seed and novice, the
accuracy, the localisation and the worst member's class and localisation accuracy, with every member's cells.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import make_executor
from qbot_lab.diagnosis.novice.causal import Novice
from qbot_lab.diagnosis.novice.sliding import slide
from qbot_lab.diagnosis.scoring import decide, score, score_positions
from qbot_lab.runs import fault_member, write_bytes
from qbot_lab.sim.config import ExperimentConfig, lab_tier, with_members

NOVICES = ("novice_d0", "dagger")


def lab_runs(study: Path, members: int, seed: int, workers: int) -> list:
    """The study's lab-tier runs of ``members`` robots and ``seed``, simulated first where missing."""
    folder = study / f"N{members}" / f"seed_{seed}" / "data" / "lab"
    if not (folder / "manifest.json").is_file():
        spec = DatasetSpec(lab_tier(with_members(ExperimentConfig(), members)), per_class=40, seed=seed + 2)
        generate(folder, spec, make_executor("process", workers))
    return list(Dataset(folder))


def scored(novice, runs: list) -> dict:
    """Accuracy, localisation and per-member cells of ``novice`` on ``runs``."""
    truth, members = [r.label for r in runs], [fault_member(r.meta["fault"]) for r in runs]
    scores, located = zip(*(novice.verdict(run) for run in runs))
    predicted = [decide(s, novice.classes_) for s in scores]
    cells = score_positions(truth, members, predicted, located, novice.classes_)["cells"]
    every = [cell for per_member in cells.values() for cell in per_member.values()]
    return {"accuracy": score(truth, predicted, novice.classes_)["accuracy"],
            "located": float(np.mean([a == b for a, b in zip(located, members)])),
            "worst_member_class": min(c["class_correct"] / c["total"] for c in every),
            "worst_member_located": min(c["located"] / c["total"] for c in every), "cells": cells}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, nargs="+", required=True)
    parser.add_argument("--study", type=Path, required=True)
    parser.add_argument("--members", default="5,10")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    sizes = [int(n) for n in args.members.split(",")]
    result: dict = {"models": [str(m) for m in args.models], "study": str(args.study), "rows": {}}
    for n in sizes:
        for seed, model in enumerate(args.models):
            runs = lab_runs(args.study, n, seed, args.workers)
            for key in NOVICES:
                row = scored(slide(Novice.load(model, key), n), runs)
                result["rows"][f"{n}/{seed}/{key}"] = row
                print(f"N = {n}, seed {seed}, {key}: {100 * row['accuracy']:.1f} %, located "
                      f"{100 * row['located']:.1f} %; worst member: class {100 * row['worst_member_class']:.0f} %, "
                      f"located {100 * row['worst_member_located']:.0f} %", flush=True)
        for key in NOVICES:
            rows = [result["rows"][f"{n}/{seed}/{key}"] for seed in range(len(args.models))]
            accuracy = [100 * r["accuracy"] for r in rows]
            worst = ", ".join(f"{100 * r['worst_member_class']:.0f}" for r in rows)
            print(f"N = {n}, {key}: {np.mean(accuracy):.1f} % [{min(accuracy):.1f}-{max(accuracy):.1f}], worst "
                  f"member {worst} %")
    write_bytes(args.out, json.dumps(result, indent=1).encode())


if __name__ == "__main__":
    main()
