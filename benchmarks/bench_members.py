"""The online step against the platoon's size: every DAgger novice of a platoon-size study, timed alone.

    python benchmarks/bench_members.py --study DIR [--repeats 5]

For each size N and seed in ``DIR`` (``qbot-lab platoons --out DIR``), the DAgger novice is fed its first lab-tier
run one sample at a time on one thread (:func:`qbot_lab.study.platoons.step_time`, the best median of
``--repeats`` passes). Prints per N the median over the seeds, per member, the networks and weights, and the
least-squares line of the step's time against N with its largest relative residual (target: at most 0.1 ms per
member; residual under 10 %).
"""

from __future__ import annotations

import argparse
import os
import statistics
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from qbot_lab.data.dataset import Dataset  # noqa: E402
from qbot_lab.diagnosis.novice.causal import Novice  # noqa: E402
from qbot_lab.study.platoons import linear_fit, step_time  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, required=True)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    sizes, medians = [], []
    for folder in sorted(args.study.glob("N*"), key=lambda f: int(f.name[1:])):
        n = int(folder.name[1:])
        times, novice = [], None
        for seed in sorted(folder.glob("seed_*")):
            if not (seed / "model" / "dagger.pt").is_file():
                continue
            novice = Novice.load(seed / "model", "dagger")
            times.append(step_time(novice, Dataset(seed / "data" / "lab").run(0), args.repeats))
        if not times:
            continue
        sizes.append(n)
        medians.append(statistics.median(times))
        print(f"N = {n:2d}: step {medians[-1]:.3f} ms (seeds {', '.join(f'{t:.3f}' for t in times)}), "
              f"{medians[-1] / n:.3f} ms per member; {len(novice.specs)} networks, {novice.parameter_count:,} weights")
    fit = linear_fit(sizes, medians)
    print(f"line: {fit['slope']:.4f} ms per member + {fit['intercept']:.4f} ms, largest residual "
          f"{100 * fit['max_relative_residual']:.1f} % (target under 10 %)")


if __name__ == "__main__":
    main()
