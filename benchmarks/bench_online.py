"""Online cost: per-step latency of the novice's networks plus the decision, on one core, over a long run.

python benchmarks/bench_online.py --model MODEL_DIR [--seconds 600] [--repeats 5]

Feeds a simulated run (default 600 s, 6001 samples) to :class:`qbot_lab.diagnosis.novice.online.OnlineClassifier`
one sample at a time and prints the median and 99th-percentile step latency, medians over repeats (target: median
at most 0.25 ms on one core; a model with a pattern decision is timed without it too, alternating, with the
ratio), the bytes a step allocates beyond its buffers (tracemalloc), and the step's floor:
the memory traffic of every weight once, measured here as the time to copy the same float32 weights (a read and a
write of each: the read alone is about half).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import tracemalloc
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from qbot_lab.diagnosis.models import read_pattern_decisions  # noqa: E402
from qbot_lab.diagnosis.novice.causal import Novice  # noqa: E402
from qbot_lab.diagnosis.novice.online import OnlineClassifier, step_times  # noqa: E402
from qbot_lab.sim.config import ExperimentConfig  # noqa: E402
from qbot_lab.sim.experiment import simulate  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--seconds", type=float, default=600.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    novice = Novice.load(args.model)
    decision = read_pattern_decisions(args.model).get("dagger")
    run = simulate(ExperimentConfig().replace(sim={"duration": args.seconds}, fault={"name": "fdi"}), [1])[0]
    medians, tails, bare = [], [], []
    for _ in range(args.repeats):
        novice.pattern_ = decision
        times = step_times(novice, run)
        medians.append(np.median(times) * 1e3)
        tails.append(np.percentile(times, 99) * 1e3)
        if decision is not None:  # the same step with the minimum-norm rule alone, alternating
            novice.pattern_ = None
            bare.append(np.median(step_times(novice, run)) * 1e3)
    novice.pattern_ = decision
    print(f"{len(novice.specs)} networks of {novice.params.hidden}, history {novice.params.history}, "
          f"{run.samples} steps x {args.repeats}, float32")
    median = statistics.median(medians)
    print(f"per-step latency: median {median:.3f} ms, p99 {statistics.median(tails):.3f} ms (target <= 0.25 ms)")
    if decision is not None:
        rule = statistics.median(bare)
        print(f"with the model's pattern decision (pattern.json); the rule alone: median {rule:.3f} ms, so the "
              f"decision costs {median - rule:.3f} ms a step ({median / rule:.2f} x)")
    online = OnlineClassifier(novice, run.robots)
    for k in range(50):
        online.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k])
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    for k in range(50, 550):
        online.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"memory allocated above the buffers while stepping: peak {peak - base} bytes (the returned decision)")
    weights = list(online._weights)
    copies = [np.empty_like(w) for w in weights]
    size = sum(w.nbytes for w in weights)
    floors = []
    for _ in range(200):
        start = time.perf_counter()
        for w, c in zip(weights, copies):
            np.copyto(c, w)
        floors.append(time.perf_counter() - start)
    floor = statistics.median(floors) * 1e3
    print(f"floor: the weights are {size / 1e6:.2f} MB; copying them once takes {floor:.3f} ms here (reading "
          f"alone about {floor / 2:.3f} ms), so a step costs {median / floor:.1f} x the copy")


if __name__ == "__main__":
    main()
