"""The CAV platoon's extended expert at N vehicles, with and without the decision on the whole residual pattern.

    python benchmarks/cav_members_pattern.py --members 10 --seed 0 --out cavN [--workers 2]

Per seed set S: D0 of ``--train-per-class`` runs per class (dataset seed 10000 + 2S), held-out runs of
``--test-per-class`` (10001 + 2S) and validation runs of ``--validation-per-class`` (20000 + S), every fault at any
member (:func:`~qbot_lab.cav.config.with_members`). The expert is fitted on D0 (:func:`fit_experts`), its pattern
decision on the validation runs (:mod:`qbot_lab.diagnosis.pattern`, as ``train`` fits it), and both the rule alone
and the decision are scored on the held-out runs, per class and member. Writes ``cavN/cav_members_pattern.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from qbot_lab.cav.config import CAVConfig, with_members
from qbot_lab.data.dataset import Dataset, DatasetSpec, generate
from qbot_lab.data.executors import make_executor
from qbot_lab.diagnosis.expert.fitting import fit_experts
from qbot_lab.diagnosis.pattern import explained_classes, fit_pattern_decision, label_of
from qbot_lab.diagnosis.scoring import decide, score, score_positions
from qbot_lab.runs import fault_member, write_bytes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--members", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--train-per-class", type=int, default=100)
    parser.add_argument("--test-per-class", type=int, default=40)
    parser.add_argument("--validation-per-class", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    config = with_members(CAVConfig(), args.members)
    seeds = {"train": 10000 + 2 * args.seed, "test": 10001 + 2 * args.seed, "validation": 20000 + args.seed}
    sizes = {"train": args.train_per_class, "test": args.test_per_class, "validation": args.validation_per_class}
    start = time.perf_counter()
    runs = {}
    for name, seed in seeds.items():
        generate(args.out / name, DatasetSpec(config, per_class=sizes[name], seed=seed),
                 make_executor("process", args.workers))
        runs[name] = list(Dataset(args.out / name))
    simulated = time.perf_counter() - start
    classes = list(dict.fromkeys(run.label for run in runs["train"]))
    expert = fit_experts(runs["train"], classes, rng=np.random.default_rng([args.seed, 3]))["experts"][
        "transmissibility_extended"]
    fitted = time.perf_counter() - start - simulated
    judged = [expert.evidence(run) for run in runs["validation"]]
    labels = [run.label for run in runs["validation"]]
    explained = explained_classes(classes, labels, [decide(e.scores, classes) for e in judged])
    decision = fit_pattern_decision(classes, labels, [e.scores for e in judged], [e.healthy for e in judged],
                                    explained)
    truth = [run.label for run in runs["test"]]
    members = [fault_member(run.meta["fault"]) for run in runs["test"]]
    found = [expert.evidence(run) for run in runs["test"]]
    result = {"members": args.members, "seed": args.seed, "explained": explained, "simulation_s": simulated,
              "fit_s": fitted}
    for name, pattern in (("rule", None), ("pattern", decision)):
        expert.pattern_ = pattern
        predicted = [label_of(expert, e) for e in found]
        scored = score(truth, predicted, classes)
        cells = score_positions(truth, members, predicted, [e.located for e in found], classes)["cells"]
        worst = min(c["class_correct"] / c["total"] for v in cells.values() for c in v.values())
        result[name] = {"accuracy": scored["accuracy"], "per_class": scored["per_class"], "positions": cells,
                        "worst_member_class": worst}
        print(f"{name:<8} accuracy {100 * scored['accuracy']:.1f} %  " + "  ".join(
            f"{c} {v['correct']}/{v['total']}" for c, v in scored["per_class"].items())
            + f"  worst member {100 * worst:.0f} %")
    print(f"explained by the rule on the validation runs: {', '.join(explained)}; simulated in {simulated:.0f} s, "
          f"fitted in {fitted:.0f} s")
    write_bytes(args.out / "cav_members_pattern.json", json.dumps(result, indent=1).encode())


if __name__ == "__main__":
    main()
