"""Testbed throughput against bare ``mj_step`` of the same composed model, measured in one process.

    python benchmarks/bench_testbed.py [--repeats 5] [--seconds 20]

Prints, per batch size, simulated seconds per wall second on one core (``nthread=1``) and the ratio to a bare
Python loop of ``mujoco.mj_step`` on the same model and timestep (the floor the testbed cannot beat on one
core), as medians of ``--repeats`` alternating measurements; beside it the ratio with the wheel loop in numpy
between steps (``compiled=False``) instead of compiled into MuJoCo's step. Targets: one run >= 0.8, 64 >= 0.9.

The bare loop holds the wheels at a constant 3 V, so its solver settles: a run's own voltages, which the wheel
loop changes at every tick, cost MuJoCo more. The last column is the single run against a bare loop that replays
a run's own voltages tick by tick (recorded from the numpy loop, which writes them from Python): the physics the
testbed cannot avoid, so the part of the gap that is the testbed's own work.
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


def run_voltages(config: ExperimentConfig) -> np.ndarray:
    """The motor voltages of one run's every controller tick, (ticks, nu), as its wheel loop wrote them."""
    experiment = Experiment(config, runs=1, threads=1, compiled=False)
    batch, rows = experiment.testbed.batch, []
    ctrl, step = batch.bind("ctrl"), batch.step

    def recording(**kwargs) -> None:  # the numpy loop steps once per tick, after writing the voltages
        rows.append(ctrl[0].copy())
        step(**kwargs)

    batch.step = recording
    experiment.reset([0])
    while not experiment.done:
        experiment.step()
    return np.array(rows)


def bare_replay(model: mujoco.MjModel, voltages: np.ndarray, substeps: int) -> float:
    """Simulated seconds per wall second of a plain mj_step loop that applies ``voltages`` (ticks, nu), one row
    every ``substeps`` steps."""
    data = mujoco.MjData(model)
    start = time.perf_counter()
    for row in voltages:
        data.ctrl[:] = row
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    return len(voltages) * substeps * model.opt.timestep / (time.perf_counter() - start)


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
    voltages = run_voltages(config)
    print(f"{'runs at once':>12}{'testbed sim-s/s':>17}{'bare mj_step sim-s/s':>22}{'ratio':>8}"
          f"{'numpy-loop ratio':>18}{'vs replayed voltages':>22}")
    for runs in args.batch:
        ratios, ours, bare, numpy_ratios, replayed = [], [], [], [], []
        sim_total = args.seconds * runs
        for _ in range(args.repeats):
            ours.append(testbed(config, runs))
            bare.append(bare_mj_step(model, min(sim_total, 200.0)))
            ratios.append(ours[-1] / bare[-1])
            numpy_ratios.append(testbed(config, runs, compiled=False) / bare_mj_step(model, min(sim_total, 200.0)))
            if runs == 1:
                replayed.append(testbed(config, 1) / bare_replay(model, voltages, config.substeps))
        replay = f"{statistics.median(replayed):>22.3f}" if replayed else f"{'':>22}"
        print(f"{runs:>12}{statistics.median(ours):>17.1f}{statistics.median(bare):>22.1f}"
              f"{statistics.median(ratios):>8.3f}{statistics.median(numpy_ratios):>18.3f}{replay}")
    spread = np.ptp(ratios) / statistics.median(ratios)
    print(f"(last row's ratio spread over repeats: {spread:.1%})")


if __name__ == "__main__":
    main()
