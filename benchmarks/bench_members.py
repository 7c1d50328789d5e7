"""The online step against the platoon's size: every DAgger novice of a platoon-size study, timed alone.

    python benchmarks/bench_members.py --study DIR [--repeats 5]

For each size N and seed in ``DIR`` (``qbot-lab platoons --out DIR``), the DAgger novice is fed its first lab-tier
run one sample at a time on one thread (:func:`qbot_lab.study.platoons.step_time`, the best median of
``--repeats`` passes). Then the smallest size's novices, slid along every size (:mod:`qbot_lab.diagnosis.novice.
sliding`; their copies share weights, which the step reads once), on the same runs. Prints per N and novice the
median over the seeds, per member, the networks and the distinct weights, and the least-squares line of the
step's time against N with its largest relative residual (target: at most 0.1 ms per member; residual under 10 %).
"""

from __future__ import annotations

import argparse
import os
import statistics
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from qbot_lab.data.dataset import Dataset  # noqa: E402
from qbot_lab.diagnosis.novice.causal import Novice  # noqa: E402
from qbot_lab.diagnosis.novice.online import OnlineClassifier  # noqa: E402
from qbot_lab.diagnosis.novice.sliding import slide  # noqa: E402
from qbot_lab.study.platoons import linear_fit, step_time  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, required=True)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    folders = sorted(args.study.glob("N*"), key=lambda f: int(f.name[1:]))
    trained = {int(f.name[1:]): [s / "model" for s in sorted(f.glob("seed_*")) if (s / "model" / "dagger.pt").is_file()]
               for f in folders}
    trained = {n: models for n, models in trained.items() if models}  # per N, its seeds' model folders
    if not trained:
        raise SystemExit(f"no trained DAgger novice under {args.study}")
    smallest = min(trained)
    report("trained at N", {n: [(Novice.load(m, "dagger"), m.parent) for m in models]
                            for n, models in trained.items()}, args.repeats)
    base = [(Novice.load(m, "dagger"), m) for m in trained[smallest]]
    report(f"trained at N = {smallest}, slid", {n: [(slide(novice, n), args.study / f"N{n}" / m.parent.name)
                                                   for novice, m in base] for n in trained}, args.repeats)


def report(title: str, novices: dict[int, list], repeats: int) -> None:
    """Time each (novice, reproduction folder whose first lab-tier run it is fed) per N and print the line."""
    sizes, medians = [], []
    print(title)
    for n, entries in novices.items():
        times = [step_time(novice, Dataset(folder / "data" / "lab").run(0), repeats)
                 for novice, folder in entries if (folder / "data" / "lab").is_dir()]
        if not times:
            continue
        novice = entries[0][0]
        distinct = sum(w.size for w in OnlineClassifier(novice, n)._weights)
        sizes.append(n)
        medians.append(statistics.median(times))
        print(f"  N = {n:2d}: step {medians[-1]:.3f} ms (seeds {', '.join(f'{t:.3f}' for t in times)}), "
              f"{medians[-1] / n:.3f} ms per member; {len(novice.specs)} networks, {novice.parameter_count:,} "
              f"weights ({distinct:,} in the matrices a step reads)")
    fit = linear_fit(sizes, medians)
    print(f"  line: {fit['slope']:.4f} ms per member + {fit['intercept']:.4f} ms, largest residual "
          f"{100 * fit['max_relative_residual']:.1f} % (target under 10 %)")


if __name__ == "__main__":
    main()
