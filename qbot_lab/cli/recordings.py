"""``qbot-lab import`` and ``qbot-lab export``: a lab's recordings in, and runs out in the formats labs use."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from qbot_lab.cli.args import stage_bars


def register(commands) -> None:
    """Add this group's commands to the ``qbot-lab`` subparsers."""
    from qbot_lab.recordings.manifest import FORMATS
    from qbot_lab.recordings.transfer import EXPORT_FORMATS

    imp = commands.add_parser("import", help="import recorded runs (ROS 1/2 bags, QUARC MAT/CSV logs, plain CSV) "
                              "into a dataset folder")
    imp.add_argument("manifest", type=Path, help="the recordings' manifest (TOML: format "
                     f"{'/'.join(FORMATS)}, robots, runs; see docs/recordings.md)")
    imp.add_argument("--out", type=Path, required=True, help="dataset folder to create (never overwritten)")
    imp.set_defaults(handler=import_command)

    exp = commands.add_parser("export", help="write a dataset's runs as ROS bags, QUARC logs or plain CSV, with "
                              "the manifest that imports them back")
    exp.add_argument("--data", type=Path, nargs="+", required=True, help="dataset folder(s) (qbot-lab dataset)")
    exp.add_argument("--format", required=True, choices=tuple(EXPORT_FORMATS),
                     help="; ".join(f"{k}: {v[1]}" for k, v in EXPORT_FORMATS.items()))
    exp.add_argument("--out", type=Path, required=True, help="folder to create (never overwritten)")
    exp.add_argument("--rate", type=float, default=50.0,
                     help="encoder readings per second, a whole multiple of the runs' sample rate (default 50, the "
                          "Kobuki's; between samples, the counts of a wheel turning steadily)")
    exp.add_argument("--max-runs", type=int, help="export at most this many runs (in manifest order)")
    exp.set_defaults(handler=export_command)


def import_command(args: argparse.Namespace) -> None:
    from collections import Counter

    from qbot_lab.recordings.transfer import import_recordings

    start = time.perf_counter()
    with stage_bars() as progress:
        dataset = import_recordings(args.manifest, args.out, progress=lambda done, total: progress("import", done,
                                                                                                   total))
    counts = ", ".join(f"{label} {n}" for label, n in Counter(e["label"] for e in dataset["runs"]).items())
    print(f"{len(dataset['runs'])} runs ({counts}) imported from {args.manifest} into {args.out}; "
          f"{time.perf_counter() - start:.1f} s")


def export_command(args: argparse.Namespace) -> None:
    from qbot_lab.data.dataset import Dataset
    from qbot_lab.errors import QbotLabError
    from qbot_lab.recordings.transfer import export_runs

    if args.max_runs is not None and args.max_runs < 1:
        raise QbotLabError(f"--max-runs must be at least 1, got {args.max_runs}")
    runs = []
    for folder in args.data:
        dataset = Dataset(folder)
        for i, entry in enumerate(dataset.entries):
            runs.append((Path(entry["file"]).stem, dataset.run(i)))
    runs = runs[: args.max_runs]
    names = [name for name, _ in runs]
    if len(set(names)) != len(names):
        raise QbotLabError("the datasets hold runs of the same name; export them one dataset at a time")
    start = time.perf_counter()
    with stage_bars() as progress:
        manifest = export_runs(runs, args.out, args.format, args.rate,
                               progress=lambda done, total: progress("export", done, total))
    print(f"{len(runs)} runs written as {args.format} into {args.out}; import them back with: "
          f"qbot-lab import {manifest} --out DIR; {time.perf_counter() - start:.1f} s")
