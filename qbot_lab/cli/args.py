"""What the command groups share: the parser class, argument types, loading configurations and datasets, and
generating a dataset with a progress bar."""

from __future__ import annotations

import argparse
import contextlib
import math
import time
from pathlib import Path

__all__ = ["Parser", "duration", "seed", "positive_count", "class_list", "whole_numbers", "add_members", "add_executor",
           "experiment_config",
           "cav_config",
           "load_datasets", "generate_dataset", "stage_bars"]


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit code 2."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


def duration(text: str) -> float:
    """A positive, finite number of seconds (``--duration``, ``--segment``, ``--fps``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def seed(text: str) -> int:
    """A non-negative whole number (``--seed``)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must not be negative, got {text!r}")
    return value


def positive_count(text: str) -> int:
    """A whole number of at least 1 (``--per-class``)."""
    value = seed(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text!r}")
    return value


def class_list(text: str) -> tuple[str, ...]:
    """Comma-separated fault class names (``--classes motor,fdi``); checked against the platform later."""
    return tuple(name.strip() for name in text.split(",") if name.strip())


def whole_numbers(text: str, flag: str, what: str = "value") -> list[int]:
    """Distinct whole numbers of at least 0, comma-separated or LOW-HIGH ranges (``--seeds 0-4``, ``--members
    3,5,10``); anything else is one :class:`~qbot_lab.errors.ConfigError` line naming ``flag``."""
    from qbot_lab.errors import ConfigError

    numbers: list[int] = []
    for token in (t.strip() for t in text.split(",") if t.strip()):
        low, _, high = token.partition("-")
        try:
            numbers += list(range(int(low), int(high) + 1)) if high else [int(low)]
        except ValueError:
            raise ConfigError(f"{flag}: {token!r} is not a whole number or a LOW-HIGH range") from None
    if not numbers:
        raise ConfigError(f"{flag} needs at least one {what}")
    if min(numbers) < 0 or len(set(numbers)) != len(numbers):
        raise ConfigError(f"{flag} must be distinct whole numbers of at least 0, got {text!r}")
    return numbers


def add_members(parser: argparse.ArgumentParser) -> None:
    """``--members N``: a platoon of N robots, every fault class placeable at every follower and link."""
    parser.add_argument("--members", type=int,
                        help="robots in the platoon (2-10; default: the configuration's, 3), each fault drawn at any "
                             "follower or link (fault.*.robots/links = \"all\")")


def add_executor(parser: argparse.ArgumentParser, local: str = "a local process pool of --workers") -> None:
    """``--executor`` and ``--scheduler``: where a command's simulations run (``local``: what ``process`` is)."""
    parser.add_argument("--executor", choices=("process", "dask"), default="process",
                        help=f"process: {local} (default); dask: a Dask cluster; the results are the same")
    parser.add_argument("--scheduler", help="Dask scheduler address (default with --executor dask: a local cluster "
                                            "of --workers workers on 127.0.0.1)")


def experiment_config(args: argparse.Namespace, **overrides):
    """The configuration from ``--config``, with ``--members``, ``--duration`` (and other given overrides)
    applied."""
    from qbot_lab.sim.config import ExperimentConfig, load_config, with_members

    config = load_config(args.config) if args.config else ExperimentConfig()
    if getattr(args, "members", None) is not None:
        config = with_members(config, args.members)
    if args.duration is not None:
        overrides["sim"] = {"duration": args.duration}
    return config.replace(**overrides)


def generate_dataset(out: Path, spec, executor, chunk_size: int, desc: str) -> float:
    """Generate (or finish) a dataset with a progress bar; SIGTERM stops it like Ctrl-C. Returns the wall time."""
    import signal

    from tqdm import tqdm

    from qbot_lab.data.dataset import generate

    signal.signal(signal.SIGTERM, signal.default_int_handler)
    start = time.perf_counter()
    with tqdm(unit="run", desc=desc, disable=None, smoothing=0.1) as bar:

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        generate(out, spec, executor, chunk_size=chunk_size, progress=progress)
    return time.perf_counter() - start


def load_datasets(folders, max_per_class: int | None = None):
    """Runs of one or more dataset folders (at most ``max_per_class`` of each class), and the first one's
    experiment configuration."""
    from collections import Counter

    from qbot_lab.data.dataset import Dataset

    datasets = [Dataset(folder) for folder in folders]
    taken: Counter = Counter()
    runs = []
    for dataset in datasets:
        for i, label in enumerate(dataset.labels):
            if max_per_class is None or taken[label] < max_per_class:
                runs.append(dataset.run(i))
                taken[label] += 1
    return runs, datasets[0].config


def cav_config(path: Path | None):
    from qbot_lab.config import read_toml
    from qbot_lab.data.platforms import config_from_mapping

    return config_from_mapping(read_toml(path) if path else {}, "cav")


@contextlib.contextmanager
def stage_bars():
    """A ``progress(stage, done, total)`` callback with one progress bar per stage, closed on leaving; SIGTERM
    stops the work like Ctrl-C (finished stages are kept)."""
    import signal

    from tqdm import tqdm

    signal.signal(signal.SIGTERM, signal.default_int_handler)
    bars: dict = {}

    def progress(stage: str, done: int, total: int) -> None:
        bar = bars.setdefault(stage, tqdm(total=total, unit="run", desc=stage, disable=None, leave=False))
        bar.update(done - bar.n)

    try:
        yield progress
    finally:
        for bar in bars.values():
            bar.close()
