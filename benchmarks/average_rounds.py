"""The DAgger novice as the mean of its last k rounds' networks, scored on a robustness suite's points.

    python benchmarks/average_rounds.py --suite robust --rounds 1,2,3 --out average_rounds.json

For each seed folder of a finished ``qbot-lab robustness`` suite (``seed_S/model``, its ``round-NNN`` networks and
D0 ``seed_S/data/train``) and each k, the DAgger novice whose networks are the mean of the last k rounds'
(:func:`qbot_lab.diagnosis.training.dagger.averaged_novice`, calibrated on D0, as ``training.average_rounds = k``
trains it) is scored on every point of the suite and on the seed's Table 2 lab-tier runs (``seed_S/data/lab``);
k = 1 is the last round alone, the suite's own DAgger novice. Prints, per k and point, the accuracy mean [worst
seed] and the gap to the extended expert (the suite's scores), and writes every figure to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from qbot_lab.data.dataset import Dataset
from qbot_lab.diagnosis.scoring import score
from qbot_lab.diagnosis.training.dagger import averaged_novice, final_rounds
from qbot_lab.errors import QbotLabError
from qbot_lab.runs import write_bytes


def accuracy(novice, runs) -> float:
    return score([run.label for run in runs], novice.predict(runs), novice.classes_)["accuracy"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", type=Path, required=True, help="a finished qbot-lab robustness folder")
    parser.add_argument("--rounds", default="1,2,3", help="the k values, comma-separated (default 1,2,3)")
    parser.add_argument("--seeds", default=None, help="the suite's training seeds to score, comma-separated "
                        "(default: all of them)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    try:
        suite = json.loads((args.suite / "robustness.json").read_text())
        ks = [int(k) for k in args.rounds.split(",")]
        seeds = suite["asked"]["seeds"] if args.seeds is None else [int(s) for s in args.seeds.split(",")]
    except (OSError, json.JSONDecodeError, ValueError) as exc:
        sys.exit(f"error: {exc}")
    if not suite.get("complete") or min(ks) < 1 or not set(seeds) <= set(suite["asked"]["seeds"]):
        sys.exit("error: the suite must be finished, every k at least 1 and every seed one of the suite's")
    points = [list(Dataset(args.suite / point["dataset"])) for point in suite["points"]]
    names = [" / ".join(point["at"]) for point in suite["points"]] + ["Table 2, lab tier"]
    figures: dict = {"suite": str(args.suite), "points": names, "seeds": {}}
    for s in seeds:
        folder = args.suite / f"seed_{s}"
        epochs = json.loads((folder / "model" / "log.json").read_text())["epochs"]
        last = max(entry["epoch"] for entry in epochs)
        d0, lab = list(Dataset(folder / "data" / "train")), list(Dataset(folder / "data" / "lab"))
        expert = [p["transmissibility_extended"]["accuracy"] for p in suite["scores"][str(s)]]
        expert.append(suite["table2"][str(s)]["paper"]["transmissibility_extended"])
        figures["seeds"][str(s)] = {"expert": expert, "k": {}}
        for k in ks:
            try:
                novice = averaged_novice(folder / "model", final_rounds(last, k), d0)
            except QbotLabError as exc:
                sys.exit(f"error: {exc}")
            figures["seeds"][str(s)]["k"][str(k)] = [accuracy(novice, runs) for runs in [*points, lab]]
            print(f"seed {s}, k = {k}: " + ", ".join(f"{100 * a:.1f}" for a in figures["seeds"][str(s)]["k"][str(k)]),
                  flush=True)
    seeds = list(figures["seeds"].values())
    print("\n| point | expert | " + " | ".join(f"k = {k}: mean [worst], gap mean / worst" for k in ks) + " |")
    print("|---|---|" + "---|" * len(ks))
    for i, name in enumerate(names):
        expert = np.array([seed["expert"][i] for seed in seeds])
        cells = []
        for k in ks:
            novice = np.array([seed["k"][str(k)][i] for seed in seeds])
            gap = novice - expert
            cells.append(f"{100 * novice.mean():.1f} [{100 * novice.min():.1f}], "
                         f"{100 * gap.mean():+.1f} / {100 * gap.min():+.1f}")
        print(f"| {name} | {100 * expert.mean():.1f} | " + " | ".join(cells) + " |")
    write_bytes(args.out, json.dumps(figures, indent=1).encode())
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
