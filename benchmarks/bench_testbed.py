"""Testbed throughput against bare ``mj_step`` of the same composed model, measured in one process.

    python benchmarks/bench_testbed.py [--repeats 5] [--seconds 20]

Prints, per batch size, simulated seconds per wall second on one core (``nthread=1``) and the ratio to a bare
Python loop of ``mujoco.mj_step`` on the same model and timestep (the floor the testbed cannot beat on one
core), as medians of ``--repeats`` alternating measurements; beside it the ratio with the wheel loop in numpy
between steps (``compiled=False``) instead of compiled into MuJoCo's step. Targets: one run >= 0.8, 64 >= 0.9.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np

from qbot_lab.sim.config import ExperimentConfig
from qbot_lab.sim.experiment import Experiment


def bare_mj_step(model: mujoco.MjModel, sim_seconds: float) -> float:
    """Simulated seconds per wall second of a plain mj_step loop, wheels at a constant 3 V."""
    data = mujoco.MjData(model)
    data.ctrl[:] = 3.0
    steps = int(round(sim_seconds / model.opt.timestep))
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return sim_seconds / (time.perf_counter() - start)


def testbed(config: ExperimentConfig, runs: int, compiled: bool = True) -> float:
    """Simulated seconds per wall second (summed over the batch) of full platoon runs, controllers included."""
    experiment = Experiment(config, runs=runs, threads=1, compiled=compiled)
    start = time.perf_counter()
    experiment.reset(list(range(runs)))
    while not experiment.done:
        experiment.step()
    return runs * config.sim.duration / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per measurement and run")
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 16, 64])
    args = parser.parse_args()
    config = ExperimentConfig().replace(sim={"duration": args.seconds})
    model = Experiment(config).testbed.model
    print(f"model: {model.nbody - 1} bodies, nv={model.nv}, nu={model.nu}, dt={model.opt.timestep} s, "
          f"mujoco {mujoco.__version__}; medians of {args.repeats}")
    print(f"{'runs at once':>12}{'testbed sim-s/s':>17}{'bare mj_step sim-s/s':>22}{'ratio':>8}"
          f"{'numpy-loop ratio':>18}")
    for runs in args.batch:
        ratios, ours, bare, numpy_ratios = [], [], [], []
        sim_total = args.seconds * runs
        for _ in range(args.repeats):
            ours.append(testbed(config, runs))
            bare.append(bare_mj_step(model, min(sim_total, 200.0)))
            ratios.append(ours[-1] / bare[-1])
            numpy_ratios.append(testbed(config, runs, compiled=False) / bare_mj_step(model, min(sim_total, 200.0)))
        print(f"{runs:>12}{statistics.median(ours):>17.1f}{statistics.median(bare):>22.1f}"
              f"{statistics.median(ratios):>8.3f}{statistics.median(numpy_ratios):>18.3f}")
    spread = np.ptp(ratios) / statistics.median(ratios)
    print(f"(last row's ratio spread over repeats: {spread:.1%})")


if __name__ == "__main__":
    main()
