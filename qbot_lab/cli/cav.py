"""``qbot-lab cav ...``: the paper's linear CAV platoon (five vehicles, or any number with ``--members``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from qbot_lab.cli.args import Parser, cav_config, class_list, duration, generate_dataset, seed
from qbot_lab.errors import QbotLabError


def register(commands) -> None:
    """Add this group's commands to the ``qbot-lab`` subparsers."""
    cav = commands.add_parser("cav", help="the paper's five-vehicle linear CAV platoon (Sections 3-7)")
    cav_commands = cav.add_subparsers(dest="cav_command", required=True, parser_class=Parser)
    cav_data = cav_commands.add_parser("dataset", help="generate CAV runs in the dataset format (resumable)")
    cav_data.add_argument("--per-class", type=int, required=True, help="runs per fault class (paper: 2000)")
    cav_data.add_argument("--seed", type=seed, default=0, help="dataset seed (default 0)")
    cav_data.add_argument("--out", type=Path, required=True, help="dataset folder")
    cav_data.add_argument("--classes", type=class_list, default=("motor", "fdi", "delay"),
                          help="comma-separated classes (default motor,fdi,delay)")
    cav_data.add_argument("--workers", type=int, default=1, help="parallel workers (default 1)")
    cav_data.add_argument("--duration", type=duration,
                          help="run length in s (default: the configuration's, 50 s, the paper's)")
    cav_data.add_argument("--config", type=Path, help="TOML file with CAV configuration overrides")
    cav_data.add_argument("--members", type=int,
                          help="vehicles in the platoon (3-100; default: the configuration's, the paper's five): "
                               "the paper's five models, then drawn ones, each fault drawn at any member")
    cav_data.set_defaults(handler=cav_dataset)
    cav_ops = cav_commands.add_parser("operators", help="model-based transmissibility vs identified FIR operator")
    cav_ops.add_argument("--runs", type=int, default=200, help="noise-free FDI runs to identify from (default 200)")
    cav_ops.add_argument("--out", type=Path, required=True, help="folder for operators.json and operators.png")
    cav_ops.set_defaults(handler=cav_operators)
    cav_ex = cav_commands.add_parser("example", help="Section 7's switching example, classified window by window")
    cav_ex.add_argument("--train", type=Path, required=True,
                        help="CAV training dataset (its platoon; the expert is fitted on it unless --model gives one)")
    cav_ex.add_argument("--model", type=Path, help="a model trained on CAV runs (qbot-lab train): adds its novice")
    cav_ex.add_argument("--seed", type=seed, default=0, help="run seed (default 0)")
    cav_ex.add_argument("--out", type=Path, required=True, help="folder for example.json, example.png, run file")
    cav_ex.set_defaults(handler=cav_example)


def cav_dataset(args: argparse.Namespace) -> None:
    from qbot_lab.data.dataset import DatasetSpec
    from qbot_lab.data.executors import make_executor

    config = cav_config(args.config)
    if args.members is not None:
        from qbot_lab.cav.config import with_members

        config = with_members(config, args.members)
    if args.duration is not None:
        config = config.replace(sim={"duration": args.duration})
    spec = DatasetSpec(config=config, per_class=args.per_class, seed=args.seed, classes=args.classes)
    wall = generate_dataset(args.out, spec, make_executor("process", args.workers), 500, "cav dataset")
    runs = args.per_class * len(spec.classes)
    print(f"{runs} CAV runs ({', '.join(spec.classes)} x {args.per_class}) in {args.out}: {wall:.1f} s "
          f"({runs / wall:.1f} runs/s)")


def cav_operators(args: argparse.Namespace) -> None:
    import json

    from qbot_lab.cav.config import CAVConfig
    from qbot_lab.runs import write_bytes
    from qbot_lab.study.cav_example import operator_check, plot_operator_check

    if args.runs < 1:
        raise QbotLabError(f"--runs must be at least 1, got {args.runs}")
    args.out.mkdir(parents=True, exist_ok=True)
    check = operator_check(CAVConfig(), list(range(args.runs)))
    write_bytes(args.out / "operators.json", json.dumps(check).encode())
    plot_operator_check(check, args.out / "operators.png")
    print(f"v2 from (v1, v3), FDI on link 1->2, {check['runs']} runs, FIR d={check['d']} r={check['r']}: largest "
          f"relative error against the model's T (0, 1/G3) on {check['omega'][0]:.1f}-{check['omega'][-1]:.1f} "
          f"rad/s: {100 * check['max_relative_error_v3']:.1f} % (v3 channel); |v1 channel| at most "
          f"{check['max_abs_v1']:.3f} (model: {check['max_abs_model_v1']:.1e}); wrote {args.out}/operators.png")


def cav_example(args: argparse.Namespace) -> None:
    from qbot_lab.study.cav_example import run_example

    results = run_example(args.train, args.model, args.seed, args.out)
    for name, result in results.items():
        parts = ", ".join(f"{s['class']} at {s['location']} {100 * s['accuracy']:.1f} %" for s in result["segments"])
        print(f"{name}: lowest residual = emulated fault in {100 * result['window_accuracy']:.1f} % of "
              f"{result['windows']} windows ({parts})")
    figures = ", ".join(sorted(p.name for p in args.out.glob("*.png")))
    print(f"wrote {args.out}/example.json, example_run.npz, {figures}")
