"""The ``qbot-lab`` command line: parses, calls the library, prints. Bad input exits 2 with one line."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from .errors import QbotLabError

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit code 2."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


def _duration(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must not be negative, got {text!r}")
    return value


def _build_parser() -> argparse.ArgumentParser:
    from .faults import fault_names

    parser = _Parser(prog="qbot-lab", description="The QBot 2e platoon fault-classification testbed.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sim = commands.add_parser("simulate", help="simulate one platoon run and save it as .npz")
    sim.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    sim.add_argument("--duration", type=_duration, help="run length in s (default: the configuration's, 50 s)")
    sim.add_argument("--fault", choices=fault_names(), help="fault class (default: the configuration's, none)")
    sim.add_argument("--config", type=Path, help="TOML file with configuration overrides")
    sim.add_argument("--robot", type=Path, help="robot MJCF to use instead of the packaged QBot 2e")
    sim.add_argument("--out", type=Path, required=True, help="output run file (.npz)")
    sim.set_defaults(handler=_simulate)
    return parser


def _simulate(args: argparse.Namespace) -> None:
    from tqdm import tqdm

    from .config import ExperimentConfig, load_config
    from .experiment import simulate
    from .metrics import summary
    from .runs import check_writable, save_run

    config = load_config(args.config) if args.config else ExperimentConfig()
    overrides: dict = {}
    if args.duration is not None:
        overrides["sim"] = {"duration": args.duration}
    if args.fault is not None:
        overrides["fault"] = {"name": args.fault}
    config = config.replace(**overrides)
    out = check_writable(args.out)
    start = time.perf_counter()
    with tqdm(total=config.sim.samples - 1, unit="sample", desc="simulate", leave=False, disable=None) as bar:
        (run,) = simulate(config, [args.seed], robot_xml=args.robot, progress=bar.update)
    wall = time.perf_counter() - start
    save_run(run, out)
    print(summary(run))
    print(f"wall time {wall:.2f} s ({config.sim.duration / wall:.0f}x real time); saved {out}")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``qbot-lab`` console script; returns the exit code."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        args.handler(args)
    except QbotLabError as exc:
        print(f"qbot-lab {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"qbot-lab {args.command}: interrupted; nothing was written", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
