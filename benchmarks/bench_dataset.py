"""Dataset generation speed: runs per second for each worker count, and the testbed/bare-mj_step ratio.

    python benchmarks/bench_dataset.py [--per-class 22] [--workers 1 2] [--repeats 3]

Each measurement generates a fresh dataset of ``3 x per-class`` runs of 50 s with the CLI's own code path
(:func:`qbot_lab.data.dataset.generate`). Between measurements, bare ``mj_step`` of the same composed platoon runs in
as many concurrent processes as there are workers, so the per-worker ratio compares like with like on this
(shared, noisy) machine. Prints medians, and the time the paper's 6000 + 4000 + 120 runs would take.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from bench_testbed import bare_mj_step

from qbot_lab.data.dataset import DatasetSpec, generate
from qbot_lab.data.executors import make_executor
from qbot_lab.sim.config import ExperimentConfig
from qbot_lab.sim.scene import compose_platoon

PAPER_RUNS = 6000 + 4000 + 120


def _bare_platoon(seconds: float) -> float:
    config = ExperimentConfig()
    return bare_mj_step(compose_platoon(config.platoon.robots, config.platoon.spacing, config.sim.timestep), seconds)


def _concurrent_bare(workers: int, seconds: float) -> float:
    """Bare mj_step sim-s/s per process, with ``workers`` processes stepping at once."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        return statistics.mean(pool.map(_bare_platoon, [seconds] * workers))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-class", type=int, default=22)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--chunk-size", type=int, default=32)
    args = parser.parse_args()
    config = ExperimentConfig()
    runs = 3 * args.per_class
    print(f"{runs} runs of {config.sim.duration:.0f} s per measurement, chunks of {args.chunk_size}; "
          f"medians of {args.repeats}")
    print(f"{'workers':>8}{'runs/s':>9}{'runs/s/worker':>15}{'sim-s/s/worker':>16}{'bare sim-s/s/proc':>19}{'ratio':>7}"
          f"{'paper set, min':>16}")
    for workers in args.workers:
        rates, bares = [], []
        for seed in range(args.repeats):
            with tempfile.TemporaryDirectory() as tmp:
                spec = DatasetSpec(config, per_class=args.per_class, seed=seed)
                start = time.perf_counter()
                generate(Path(tmp) / "ds", spec, make_executor("process", workers), chunk_size=args.chunk_size)
                rates.append(runs / (time.perf_counter() - start))
            bares.append(_concurrent_bare(workers, 100.0))
        rate, bare = statistics.median(rates), statistics.median(bares)
        per_worker = rate * config.sim.duration / workers
        print(f"{workers:>8}{rate:>9.2f}{rate / workers:>15.2f}{per_worker:>16.1f}{bare:>19.1f}"
              f"{per_worker / bare:>7.3f}{PAPER_RUNS / rate / 60:>16.1f}")


if __name__ == "__main__":
    main()
