"""Online cost: per-step latency of the novice's networks plus the decision, on one core, over a long run.

    python benchmarks/bench_online.py --model MODEL_DIR [--seconds 600] [--repeats 5]

Feeds a simulated run (default 600 s, 6001 samples) to :class:`qbot_lab.diagnosis.online.OnlineClassifier` one sample at
a time and prints the median and 99th-percentile step latency, medians over repeats. Target: under 1 ms.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from qbot_lab.diagnosis.novice import Novice  # noqa: E402
from qbot_lab.diagnosis.online import OnlineClassifier  # noqa: E402
from qbot_lab.sim.config import ExperimentConfig  # noqa: E402
from qbot_lab.sim.experiment import simulate  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--seconds", type=float, default=600.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    novice, _ = Novice.load(args.model)
    run = simulate(ExperimentConfig().replace(sim={"duration": args.seconds}, fault={"name": "fdi"}), [1])[0]
    medians, tails = [], []
    for _ in range(args.repeats):
        online = OnlineClassifier(novice, run.robots)
        times = np.empty(run.samples)
        for k in range(run.samples):
            start = time.perf_counter()
            online.step(run.v[:, k], run.yaw_rate[:, k])
            times[k] = time.perf_counter() - start
        medians.append(np.median(times) * 1e3)
        tails.append(np.percentile(times, 99) * 1e3)
    print(f"{len(novice.specs)} networks of {novice.params.hidden}, history {novice.params.history}, "
          f"{run.samples} steps x {args.repeats}")
    print(f"per-step latency: median {statistics.median(medians):.3f} ms, p99 {statistics.median(tails):.3f} ms "
          f"(target < 1 ms)")


if __name__ == "__main__":
    main()
