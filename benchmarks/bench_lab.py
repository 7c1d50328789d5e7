"""What the lab tier costs: wall time of lab-tier runs against design-tier runs of the same length, one process.

    python benchmarks/bench_lab.py [--repeats 7] [--seconds 30] [--batch 1 16]

Alternates a design-tier and a lab-tier batch (``presets/lab.toml`` over the same configuration) and prints the
median wall times and the median of the per-pair ratios (lab / design; the target is at most 1.15).
"""

from __future__ import annotations

import argparse
import statistics
import time

from qbot_lab.sim.config import ExperimentConfig, lab_tier
from qbot_lab.sim.experiment import simulate


def wall(config: ExperimentConfig, runs: int) -> float:
    """Wall seconds to simulate ``runs`` runs stepped together on one thread."""
    start = time.perf_counter()
    simulate(config, list(range(runs)))
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 16])
    args = parser.parse_args()
    design = ExperimentConfig().replace(sim={"duration": args.seconds})
    lab = lab_tier(design)
    print(f"{args.seconds:g} s runs, medians of {args.repeats} alternating pairs")
    print(f"{'runs at once':>12}{'design s':>10}{'lab s':>10}{'lab/design':>12}")
    for runs in args.batch:
        wall(design, runs), wall(lab, runs)  # warm-up: imports, model compilation caches
        pairs = [(wall(design, runs), wall(lab, runs)) for _ in range(args.repeats)]
        ratios = [b / a for a, b in pairs]
        print(f"{runs:>12}{statistics.median(a for a, _ in pairs):>10.3f}"
              f"{statistics.median(b for _, b in pairs):>10.3f}{statistics.median(ratios):>12.3f}")


if __name__ == "__main__":
    main()
