"""``qbot-lab dataset`` and ``qbot-lab verify``: labelled datasets of runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from qbot_lab.cli.args import add_executor, add_members, class_list, duration, experiment_config, generate_dataset, seed


def register(commands) -> None:
    """Add this group's commands to the ``qbot-lab`` subparsers."""
    from qbot_lab.data.dataset import DEFAULT_CLASSES

    data = commands.add_parser("dataset", help="generate a labelled dataset of runs (resumable)")
    data.add_argument("--per-class", type=int, required=True, help="runs per fault class")
    data.add_argument("--seed", type=seed, default=0, help="dataset seed (default 0); run seeds derive from it")
    data.add_argument("--workers", type=int, default=1, help="parallel workers (default 1)")
    data.add_argument("--out", type=Path, required=True, help="dataset folder (created; resumed if unfinished)")
    data.add_argument("--config", help="experiment preset (design, lab) or TOML file of overrides (default design)")
    add_members(data)
    data.add_argument("--classes", type=class_list, default=DEFAULT_CLASSES,
                      help=f"comma-separated fault classes (default {','.join(DEFAULT_CLASSES)})")
    data.add_argument("--duration", type=duration, help="run length in s (default: the configuration's, 50 s)")
    add_executor(data)
    data.add_argument("--chunk-size", type=int, default=32, help="runs simulated together per task (default 32)")
    data.set_defaults(handler=dataset_command)
    verify = commands.add_parser("verify", help="check every run file of a dataset against its checksum")
    verify.add_argument("folder", type=Path, help="dataset folder")
    verify.set_defaults(handler=verify_command)


def dataset_command(args: argparse.Namespace) -> None:
    from qbot_lab.data.dataset import DatasetSpec
    from qbot_lab.data.executors import make_executor
    from qbot_lab.errors import ConfigError

    if args.chunk_size < 1:
        raise ConfigError(f"--chunk-size must be at least 1, got {args.chunk_size}")
    spec = DatasetSpec(config=experiment_config(args), classes=args.classes, per_class=args.per_class, seed=args.seed)
    with make_executor(args.executor, args.workers, args.scheduler) as executor:  # reached before anything is written
        wall = generate_dataset(args.out, spec, executor, args.chunk_size, "dataset")
    print(f"{spec.per_class * len(spec.classes)} runs ({', '.join(spec.classes)} x {spec.per_class}) in {args.out}; "
          f"manifest {args.out / 'manifest.json'}; {wall:.1f} s")


def verify_command(args: argparse.Namespace) -> None:
    from collections import Counter

    from qbot_lab.data.dataset import Dataset

    dataset = Dataset(args.folder)
    dataset.verify()
    counts = ", ".join(f"{label} {n}" for label, n in Counter(dataset.labels).items())
    print(f"{args.folder}: {len(dataset)} runs ({counts}), every checksum valid")
