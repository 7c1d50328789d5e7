"""``qbot-lab switching`` and ``qbot-lab reproduce``: the paper's experiments."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from qbot_lab.cli.args import duration, seed


def register(commands) -> None:
    """Add this group's commands to the ``qbot-lab`` subparsers."""
    from qbot_lab.study.reproduce import PROTOCOLS, SCALES

    switch = commands.add_parser("switching", help="the switching-fault experiment with a trained model")
    switch.add_argument("--model", type=Path, required=True, help="model folder (qbot-lab train)")
    switch.add_argument("--seed", type=seed, default=0, help="run seed (default 0)")
    switch.add_argument("--segment", type=duration, default=90.0, help="seconds per fault class (default 90)")
    switch.add_argument("--out", type=Path, required=True, help="folder for switching.json and switching.png")
    switch.set_defaults(handler=switching_command)

    repro = commands.add_parser("reproduce", help="reproduce Table 2 and Figs. 8-12 end to end (resumable)")
    repro.add_argument("--scale", choices=SCALES, default="quick",
                       help="quick (minutes) or paper (the paper's sizes, about an hour here); default quick")
    repro.add_argument("--out", type=Path, default=Path("reproduction"),
                       help="output folder (default ./reproduction; resumed if unfinished)")
    repro.add_argument("--seed", type=seed, default=0, help="seed of every stage (default 0)")
    repro.add_argument("--protocol", choices=list(PROTOCOLS), default="paper",
                       help="the table first printed and kept at the top of results.json: paper (trained on the "
                            "design tier, scored on the lab tier, as the paper did) or same (scored on the design "
                            "tier); both are computed (default paper)")
    repro.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                       help="parallel simulation workers (default: all cores); results do not depend on it")
    repro.set_defaults(handler=reproduce_command)


def switching_command(args: argparse.Namespace) -> None:
    from qbot_lab.study.switching import describe_segments, switching_experiment

    result = switching_experiment(args.model, args.seed, args.out, segment=args.segment)
    print("\n".join(describe_segments(result)))
    print(f"wrote {args.out}/switching.png, switching.json, switching_run.npz")


def reproduce_command(args: argparse.Namespace) -> None:
    import signal

    from tqdm import tqdm

    from qbot_lab.errors import ConfigError
    from qbot_lab.study.reproduce import reproduce, scale
    from qbot_lab.study.switching import describe_segments

    if args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM stops cleanly, like Ctrl-C
    bars: dict[str, tqdm] = {}

    def progress(stage: str, done: int, total: int) -> None:
        bar = bars.setdefault(stage, tqdm(total=total, unit="run", desc=stage, disable=None, leave=False))
        bar.update(done - bar.n)

    start = time.perf_counter()
    try:
        results = reproduce(args.out, scale(args.scale), args.seed, args.workers,
                            say=lambda text: print(text, flush=True), progress=progress, protocol=args.protocol)
    finally:
        for bar in bars.values():
            bar.close()
    for name in sorted(results["protocols"], key=lambda n: n != args.protocol):
        entry = results["protocols"][name]
        tier = {"lab": "lab-tier", "test": "design-tier"}[entry["held_out"]]
        print(f"\nTable 2, protocol {name!r} ({args.scale} scale, seed {args.seed}; trained on the design tier, "
              f"scored on {entry['methods']['q_svm']['total']} {tier} runs; the paper's figures on the right):\n")
        print(entry["table2"])
        print("\n" + entry["dagger_lab_table"])
    print("\nswitching-fault run (DAgger novice, online):")
    print("\n".join(describe_segments({"segments": results["switching"]})))
    stages = results["timings"]["stages_s"]
    print(f"\nstage times: {', '.join(f'{k} {v:.0f} s' for k, v in stages.items())}; "
          f"this call {time.perf_counter() - start:.0f} s")
    figures = ", ".join(sorted(p.name for p in (args.out / "figures").glob("*.png")))
    print(f"wrote {args.out}/results.json, table2.md, figures/ ({figures})")
