"""A reproduction on a local Dask cluster against the local process pools: wall times, their ratio, same tables.

    python benchmarks/bench_dask.py [--per-class 40] [--workers 2] [--repeats 3]

Each measurement runs a fresh reduced reproduction (``--per-class`` D0 runs per class, 10 held-out runs per class
and protocol, the quick training with two DAgger epochs, no lab-rollout model) once with ``executor="process"``
(process pools of ``--workers`` for the datasets, the rollouts on as many MuJoCo threads) and once with
``executor="dask"`` (a LocalCluster of ``--workers`` single-thread workers on 127.0.0.1, started inside the timed
call), alternating which goes first. Prints each pair, the median ratio dask / process (target at most 1.15), and
whether the two tables are identical.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from qbot_lab.study.reproduce import Scale, reproduce, scale


def _timed(out: Path, size: Scale, workers: int, executor: str) -> tuple[float, dict]:
    start = time.perf_counter()
    results = reproduce(out, size, seed=0, workers=workers, executor=executor, lab_rollouts=False)
    return time.perf_counter() - start, results["protocols"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-class", type=int, default=40)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    quick = scale("quick")
    size = Scale("bench", train_per_class=args.per_class, test_per_class=10, switching_segment=20.0,
                 training=replace(quick.training, dagger_epochs=2), lab_rollouts=False)
    ratios, same = [], True
    with tempfile.TemporaryDirectory(prefix="bench-dask-") as tmp:
        for repeat in range(args.repeats):
            order = ("process", "dask") if repeat % 2 == 0 else ("dask", "process")
            walls, tables = {}, {}
            for executor in order:
                walls[executor], tables[executor] = _timed(Path(tmp) / f"{executor}-{repeat}", size, args.workers,
                                                           executor)
            same &= json.dumps(tables["process"], sort_keys=True) == json.dumps(tables["dask"], sort_keys=True)
            ratios.append(walls["dask"] / walls["process"])
            print(f"repeat {repeat}: process {walls['process']:.1f} s, dask {walls['dask']:.1f} s, "
                  f"ratio {ratios[-1]:.3f}", flush=True)
    print(f"dask / process wall time: median {statistics.median(ratios):.3f} over {args.repeats} pairs "
          f"(target <= 1.15); tables identical: {same}")


if __name__ == "__main__":
    main()
