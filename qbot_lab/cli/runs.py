"""``qbot-lab simulate``: one platoon run."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from qbot_lab.cli.args import add_members, duration, experiment_config, seed


def register(commands) -> None:
    """Add this group's commands to the ``qbot-lab`` subparsers."""
    from qbot_lab.sim.faults import fault_names

    sim = commands.add_parser("simulate", help="simulate one platoon run and save it as .npz")
    sim.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    sim.add_argument("--duration", type=duration, help="run length in s (default: the configuration's, 50 s)")
    sim.add_argument("--fault", choices=fault_names(), help="fault class (default: the configuration's, none)")
    sim.add_argument("--config", help="experiment preset (design, lab) or TOML file of overrides (default design)")
    add_members(sim)
    sim.add_argument("--robot", type=Path, help="robot MJCF to use instead of the packaged QBot 2e")
    sim.add_argument("--out", type=Path, required=True, help="output run file (.npz)")
    sim.set_defaults(handler=simulate_command)


def simulate_command(args: argparse.Namespace) -> None:
    from tqdm import tqdm

    from qbot_lab.data.metrics import summary
    from qbot_lab.runs import check_writable, save_run
    from qbot_lab.sim.experiment import simulate

    config = experiment_config(args, **({"fault": {"name": args.fault}} if args.fault else {}))
    out = check_writable(args.out)
    start = time.perf_counter()
    with tqdm(total=config.sim.samples - 1, unit="sample", desc="simulate", leave=False, disable=None) as bar:
        (run,) = simulate(config, [args.seed], robot_xml=args.robot, progress=bar.update)
    wall = time.perf_counter() - start
    save_run(run, out)
    print(summary(run))
    print(f"wall time {wall:.2f} s ({config.sim.duration / wall:.0f}x real time); saved {out}")
