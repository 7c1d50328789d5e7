"""What mitigation costs: wall time of closed-loop runs (the policies acting, the range sensor on) against plain
runs of the same configuration and seeds, one process.

    python benchmarks/bench_loop.py --model DIR [--repeats 5] [--seconds 30] [--batch 1 16] [--fault fdi]

Alternates a plain batch (``simulate``, the design tier's scene without rays), a batch with the range sensor on
but no driver, a batch under mitigation with the oracle deciding (the policies' and the range law's own cost), and a
closed-loop batch under the DAgger novice (:func:`qbot_lab.loop.engine.run_closed_loop`: mitigation plus the
online classifier, whose step has its own benchmark, ``bench_online.py``), and prints the median wall times and the
medians of the per-repeat ratios against the plain batch (the target for a run under mitigation is at most 1.30).
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time
from pathlib import Path

from qbot_lab.diagnosis.models import experiment_config
from qbot_lab.diagnosis.novice.causal import Novice
from qbot_lab.diagnosis.novice.online import OnlineClassifier
from qbot_lab.loop.engine import run_closed_loop
from qbot_lab.loop.drivers import ClassifierDriver, Oracle
from qbot_lab.sim.experiment import simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True, help="trained model folder")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 16])
    parser.add_argument("--fault", default="fdi")
    args = parser.parse_args()
    config = experiment_config(args.model).replace(sim={"duration": args.seconds}, fault={"name": args.fault})
    novice = Novice.load(args.model)
    ranged = config.replace(range={"enabled": True})
    for runs in args.batch:
        seeds = list(range(runs))
        jobs = {
            "plain": lambda seeds=seeds: simulate(config, seeds),
            "range sensor": lambda seeds=seeds: simulate(ranged, seeds),
            "mitigation": lambda seeds=seeds: run_closed_loop(config, seeds, Oracle()),
            "closed loop": lambda seeds=seeds: run_closed_loop(config, seeds, ClassifierDriver(
                functools.partial(OnlineClassifier, novice, 3), "dagger", config.sim.sample_time)),
        }
        times: dict[str, list[float]] = {name: [] for name in jobs}
        for _ in range(args.repeats):
            for name, job in jobs.items():
                start = time.perf_counter()
                job()
                times[name].append(time.perf_counter() - start)
        plain = times["plain"]
        print(f"batch of {runs} run(s), {args.seconds:.0f} s each, {args.repeats} repeats, one thread:")
        for name, walls in times.items():
            ratio = statistics.median(w / p for w, p in zip(walls, plain))
            print(f"  {name:>12}: median {statistics.median(walls):.2f} s, {ratio:.2f} x plain")


if __name__ == "__main__":
    main()
