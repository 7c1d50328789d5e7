"""Which DAgger round to keep, chosen by agreement with the expert on fresh runs of the rollouts' tier.

    python benchmarks/select_round.py --suite robust --per-class 20 --out select_round.json

The quick preset's validation runs come from the design tier, where every round scores 100 %, so they cannot
choose a round. Runs of the rollouts' (randomised) tier can, without a label: the expert names each from its
measured speeds, as it labels DAgger's rollouts. For each seed a ``qbot-lab robustness`` suite has finished,
every candidate (the D0 novice, each round's networks, the final DAgger novice) is run on ``--per-class`` fresh
runs a class of that tier (seeds of their own, never a dataset's nor a rollout's) and its agreement with the
expert measured: the share of runs whose class both name, and of samples whose decisions agree. The
candidate with the highest run agreement (then sample agreement) is picked and scored on every point of the suite
and on the seed's Table 2 lab-tier runs beside the final DAgger novice (the suite's own). Writes every figure to
``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from qbot_lab.data.dataset import Dataset
from qbot_lab.diagnosis.models import load_model
from qbot_lab.diagnosis.novice.causal import Novice
from qbot_lab.diagnosis.scoring import score
from qbot_lab.diagnosis.training.config import TrainingConfig, rollout_config
from qbot_lab.diagnosis.training.rollouts import disagreement, expert_decisions, rollouts
from qbot_lab.errors import QbotLabError
from qbot_lab.runs import write_bytes

SELECTION_EPOCH = 997  # rollouts' seed stream 1000 + epoch: 1001.. are DAgger's epochs, 1999 the validation runs'


def candidates(folder: Path, last: int) -> dict[str, Novice]:
    """The novices one training leaves: its D0 stage, each round's, and the final DAgger novice."""
    found = {"D0": Novice.load(folder, "novice_d0")}
    found.update({f"round {r}": Novice.load(folder, f"round-{r:03d}") for r in range(1, last + 1)})
    found["final"] = Novice.load(folder, "dagger")
    return found


def agreement(expert, novice: Novice, runs) -> tuple[float, float]:
    """The share of runs whose class the novice and the expert both name, and of decided samples where
    their decisions agree."""
    ours, theirs = novice.predict(runs), expert.predict(runs)
    same_runs = float(np.mean([a == b for a, b in zip(ours, theirs)]))
    decided = differ = 0
    for run in runs:
        norms = novice.group_norms(run)
        d, x = disagreement(expert, novice, run, norms, expert_decisions(expert, run, novice.params.window))
        decided, differ = decided + int(d.sum()), differ + int(x.sum())
    return same_runs, 1.0 - differ / max(decided, 1)


def accuracy(novice: Novice, runs) -> float:
    return score([run.label for run in runs], novice.predict(runs), novice.classes_)["accuracy"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", type=Path, required=True, help="a qbot-lab robustness folder")
    parser.add_argument("--per-class", type=int, default=20, help="selection runs per class (default 20)")
    parser.add_argument("--seeds", default=None, help="training seeds the suite has finished, comma-separated "
                        "(default: all it has)")
    parser.add_argument("--threads", type=int, default=2, help="MuJoCo threads of the selection runs (default 2)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    try:
        suite = json.loads((args.suite / "robustness.json").read_text())
        seeds = suite["seeds_done"] if args.seeds is None else [int(s) for s in args.seeds.split(",")]
    except (OSError, json.JSONDecodeError, ValueError, KeyError) as exc:
        sys.exit(f"error: {exc}")
    if args.per_class < 1 or not set(seeds) <= set(suite["seeds_done"]):
        sys.exit("error: --per-class must be at least 1 and every seed one the suite has finished")
    points = [list(Dataset(args.suite / point["dataset"])) for point in suite["points"]]
    names = [" / ".join(point["at"]) for point in suite["points"]] + ["Table 2, lab tier"]
    figures: dict = {"suite": str(args.suite), "per_class": args.per_class, "points": names, "seeds": {}}
    for s in seeds:
        folder = args.suite / f"seed_{s}" / "model"
        try:
            model = load_model(folder)
            log = json.loads((folder / "log.json").read_text())
            settings = TrainingConfig(**{**log["settings"], "hidden": tuple(log["settings"]["hidden"])})
            found = candidates(folder, max(entry["epoch"] for entry in log["epochs"]))
        except (QbotLabError, OSError, json.JSONDecodeError, TypeError) as exc:
            sys.exit(f"error: {exc}")
        expert, classes = model["transmissibility_extended"], model.classes_
        runs = rollouts(rollout_config(model.config, settings), classes, args.per_class * len(classes),
                        settings.seed, SELECTION_EPOCH, threads=args.threads)
        agreed = {name: agreement(expert, novice, runs) for name, novice in found.items()}
        picked = max(agreed, key=lambda name: agreed[name])
        lab = list(Dataset(args.suite / f"seed_{s}" / "data" / "lab"))
        scored = {name: [accuracy(found[name], p) for p in [*points, lab]] for name in dict.fromkeys([picked, "final"])}
        expert_scores = [p["transmissibility_extended"]["accuracy"] for p in suite["scores"][str(s)]]
        expert_scores.append(suite["table2"][str(s)]["paper"]["transmissibility_extended"])
        figures["seeds"][str(s)] = {"agreement": {k: list(v) for k, v in agreed.items()}, "picked": picked,
                                    "expert": expert_scores, "picked_scores": scored[picked],
                                    "final_scores": scored["final"],
                                    "selection_runs_expert_accuracy": accuracy(expert, runs)}
        print(f"seed {s}: " + ", ".join(f"{k} {100 * a:.1f}/{100 * b:.2f}" for k, (a, b) in agreed.items())
              + f"; picked {picked}", flush=True)
    seeds_done = list(figures["seeds"].values())
    print("\n| point | expert | final DAgger novice, mean [worst] | picked, mean [worst] | picked - final, mean |")
    print("|---|---|---|---|---|")
    for i, name in enumerate(names):
        expert = np.array([seed["expert"][i] for seed in seeds_done])
        final = np.array([seed["final_scores"][i] for seed in seeds_done])
        picked = np.array([seed["picked_scores"][i] for seed in seeds_done])
        print(f"| {name} | {100 * expert.mean():.1f} | {100 * final.mean():.1f} [{100 * final.min():.1f}] | "
              f"{100 * picked.mean():.1f} [{100 * picked.min():.1f}] | {100 * (picked - final).mean():+.1f} |")
    write_bytes(args.out, json.dumps(figures, indent=1).encode())
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
