"""``qbot-lab switching``, ``reproduce``, ``sweep``, ``closed-loop``, ``open-set``, ``robustness`` and ``platoons``:
the paper's experiments, where each method breaks, what it makes of faults it never saw, how well the online
novices keep their expert's robustness over training seeds, and how the diagnosis grows with the platoon."""

from __future__ import annotations

import argparse
import contextlib
import os
import time
from dataclasses import replace
from pathlib import Path

from qbot_lab.cli.args import add_executor, duration, positive_count, seed, stage_bars, whole_numbers


def register(commands) -> None:
    """Add this group's commands to the ``qbot-lab`` subparsers."""
    from qbot_lab.diagnosis.detection import DETECTOR_SETS
    from qbot_lab.study.reproduce import PROTOCOLS, SCALES

    switch = commands.add_parser("switching", help="the switching-fault experiment with a trained model")
    switch.add_argument("--model", type=Path, required=True, help="model folder (qbot-lab train)")
    switch.add_argument("--seed", type=seed, default=0, help="run seed (default 0)")
    switch.add_argument("--segment", type=duration, default=90.0, help="seconds per fault class (default 90)")
    switch.add_argument("--out", type=Path, required=True, help="folder for switching.json and switching.png")
    switch.set_defaults(handler=switching_command)

    repro = commands.add_parser("reproduce", help="reproduce Table 2 and Figs. 8-12 end to end (resumable)")
    repro.add_argument("--scale", choices=SCALES, default="quick",
                       help="quick (D0 of 100 runs a class, minutes) or paper (the paper's sizes, half an hour "
                            "or more); default quick")
    repro.add_argument("--out", type=Path, default=Path("reproduction"),
                       help="output folder (default ./reproduction; resumed if unfinished)")
    repro.add_argument("--seed", type=seed, default=0, help="seed of every stage (default 0)")
    repro.add_argument("--protocol", choices=list(PROTOCOLS), default="paper",
                       help="the table first printed and kept at the top of results.json: paper (trained on the "
                            "design tier, scored on the lab tier, as the paper did) or same (scored on the design "
                            "tier); both are computed (default paper)")
    repro.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                       help="parallel workers (default: all cores): the simulations', and with 2 or more the two "
                            "models train side by side; results do not depend on it")
    add_executor(repro, "this machine: process pools of --workers, the two models trained side by side")
    repro.add_argument("--members", type=int, default=3,
                       help="robots in the platoon (3-10; default 3, the paper's), each fault drawn at any follower "
                            "or link; the tables gain per-position rows")
    repro.add_argument("--ladder", action="store_true",
                       help="add the standard difficulty ladder (four axes, five values, 20 runs per class each) "
                            "with its figures; may be added to a finished reproduction")
    repro.add_argument("--detection", action="store_true",
                       help="calibrate the model's fault detectors on healthy design-tier runs and score them under "
                            "both protocols on healthy runs and faults that begin in 10-30 s; may be added to a "
                            "finished reproduction")
    repro.add_argument("--open-set", action="store_true",
                       help="score the model's unknown answer against every class of the fault zoo under both "
                            "protocols (qbot-lab open-set); may be added to a finished reproduction")
    repro.add_argument("--lab-rollouts", action=argparse.BooleanOptionalAction, default=None,
                       help="train the second model, whose DAgger rollouts come from the lab tier (this project's "
                            "addition, not the paper's; it doubles DAgger's rollouts and training; default: no); a "
                            "later call with it adds it to the same folder")

    sweep = commands.add_parser("sweep", help="every method of Table 2 along one difficulty axis (resumable)")
    sweep.add_argument("--model", type=Path, required=True, help="trained model folder (qbot-lab train)")
    sweep.add_argument("--train", type=Path, required=True,
                       help="the dataset the baselines are fitted on (the model's D0)")
    sweep.add_argument("--axis", required=True,
                       help="a dotted configuration key (fault.motor.amplitude, fault.delay.delay, channel.loss, "
                            "channel.latency, reference.period, ...) or fault.amplitude, fault.scale, channel.scale, "
                            "tolerance.scale, lab.scale")
    sweep.add_argument("--values", required=True, help="comma-separated numbers or LOW-HIGH ranges (1-3,3-6)")
    sweep.add_argument("--per-class", type=int, default=20, help="held-out runs per class and value (default 20)")
    sweep.add_argument("--seed", type=seed, default=0, help="sweep seed (default 0); dataset seeds derive from it")
    sweep.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel workers (default: all)")
    sweep.add_argument("--config", help="experiment preset (design, lab) or TOML the axis moves "
                                        "(default: the model's D0 configuration)")
    add_executor(sweep)
    sweep.add_argument("--retrain", action="store_true",
                       help="train a model and the baselines afresh at each value instead of keeping them fixed")
    sweep.add_argument("--train-per-class", type=int, default=100,
                       help="with --retrain: training runs per class and value (default 100)")
    sweep.add_argument("--training", default="quick", help="with --retrain: training preset or TOML (default quick)")
    sweep.add_argument("--out", type=Path, required=True, help="folder for sweep.json, sweep.png and the data")
    sweep.set_defaults(handler=sweep_command)
    repro.set_defaults(handler=reproduce_command)

    loop = commands.add_parser("closed-loop", help="each class and healthy runs under four drivers (none, oracle, "
                                                   "novice_d0, dagger) with mitigation acting on their decisions")
    loop.add_argument("--model", type=Path, required=True, help="trained model folder (qbot-lab train)")
    loop.add_argument("--per-class", type=positive_count, default=40, help="held-out runs per class (default 40)")
    loop.add_argument("--seed", type=seed, default=0, help="seed of the held-out runs (default 0)")
    loop.add_argument("--hold", type=duration, default=2.0,
                      help="seconds a classifier's new decision must persist before it acts (default 2)")
    loop.add_argument("--no-latch", action="store_true",
                      help="let a held fault decision change again (default: kept once held, as its policy changes "
                           "what the classifier sees)")
    loop.add_argument("--zoo", default="",
                      help="comma-separated fault-zoo classes the model does not know, run beside its own (the "
                           "right decision for them is unknown: qbot-lab detect --unknown; default none)")
    loop.add_argument("--lab-scale", type=float, default=0.0,
                      help="run the loop on the lab tier, its departures times this (default 0: the model's own "
                           "tier); pair it with a lab's detectors (--detectors adapted)")
    loop.add_argument("--detectors", choices=DETECTOR_SETS, default="training",
                      help="the detector set the novices alarm with: calibrated on the training tier (default), "
                           "commissioned on healthy runs of the robots or adapted on unlabelled ones (qbot-lab "
                           "detect --commission / --adapt)")
    loop.add_argument("--no-video", action="store_true", help="skip the example video")
    loop.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                      help="MuJoCo threads here, or Dask workers of a local cluster (default: all cores)")
    add_executor(loop, "this process, on --workers MuJoCo threads")
    loop.add_argument("--out", type=Path, required=True,
                      help="folder for closed_loop.json, spacing.png and example.mp4 (resumed if unfinished)")
    loop.set_defaults(handler=closed_loop_command)

    from qbot_lab.study.open_set import ZOO

    opened = commands.add_parser("open-set", help="faults nobody trained for: a model's unknown answer against "
                                                  "every class of the fault zoo on the lab tier (QBot) or its own "
                                                  "(CAV)")
    opened.add_argument("--model", type=Path, required=True, help="trained model folder (qbot-lab train)")
    opened.add_argument("--train", type=Path,
                        help="the model's D0 dataset: the eight baselines' open-set variants beside its methods")
    opened.add_argument("--zoo", default="",
                        help=f"comma-separated zoo classes to score (default: all the model's platform has; the "
                             f"QBot's: {','.join(ZOO)}; the CAV platoon lacks encoder)")
    opened.add_argument("--alpha", type=float, default=0.02,
                        help="share of known runs the unknown answer may take (default 0.02)")
    opened.add_argument("--per-class", type=positive_count, default=40,
                        help="lab-tier runs per known and per zoo class (default 40)")
    opened.add_argument("--calibration-per-class", type=positive_count, default=100,
                        help="held-out training-tier runs per known class the unknown answer is calibrated on "
                             "(default 100)")
    opened.add_argument("--commission-per-class", type=int, default=0,
                        help="scoring-tier runs per known class a lab records to recalibrate the answer on its own "
                             "robots (their labels are not read): a second row (default 0: none)")
    opened.add_argument("--lab-scale", type=float,
                        help="the scoring tier: the lab preset's departures times this (0: the training tier; "
                             "default 1, and 0 for a CAV model: the platoon has one tier)")
    opened.add_argument("--seed", type=seed, default=0, help="seed of the runs (default 0)")
    opened.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel workers (default: all)")
    opened.add_argument("--out", type=Path, required=True,
                        help="folder for open_set.json, open_set.md, open_set.png and the runs (resumed)")
    opened.set_defaults(handler=open_set_command)

    robust = commands.add_parser("robustness", help="the robustness suite: each training seed's quick "
                                                     "reproduction scored beyond the lab tier (resumable)")
    robust.add_argument("--seeds", default="0-4", help="training seeds, comma-separated or LOW-HIGH (default 0-4)")
    robust.add_argument("--training", default="quick",
                        help="training preset or TOML every seed trains with (default quick)")
    robust.add_argument("--per-class", type=positive_count, default=20,
                        help="held-out runs per class and point (default 20)")
    robust.add_argument("--lab-scales", default="1,1.5,2",
                        help="lab departures multiplied (default 1,1.5,2; past 2.5 the wheel friction leaves its "
                             "physical range)")
    robust.add_argument("--fault-scales", default="1,0.5,0.25",
                        help="motor-noise and FDI amplitudes multiplied, on the lab tier (default 1,0.5,0.25)")
    robust.add_argument("--channel-scales", default="1,5,10",
                        help="the radio's loss and bad-spell chances multiplied, on the lab tier (default 1,5,10)")
    robust.add_argument("--lab-rollouts", action=argparse.BooleanOptionalAction, default=True,
                        help="train and score each seed's lab-rollout model too (default: yes)")
    robust.add_argument("--reuse-data", type=Path,
                        help="another suite's folder: its datasets, where the same, are linked, not simulated again")
    robust.add_argument("--seed", type=seed, default=0, help="seed of the held-out points' runs (default 0)")
    robust.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel workers (default: all)")
    robust.add_argument("--out", type=Path, required=True,
                        help="folder for robustness.json, robustness.png, the points' runs and each seed's "
                             "reproduction (resumed)")
    robust.set_defaults(handler=robustness_command)

    sizes = commands.add_parser("platoons", help="Table 2, per-position scores and the diagnosis' cost at several "
                                                 "platoon sizes, over training seeds (resumable)")
    sizes.add_argument("--members", default="3,5,10", help="platoon sizes, 3-10, comma-separated or LOW-HIGH "
                                                          "(default 3,5,10)")
    sizes.add_argument("--seeds", default="0-2", help="training seeds, comma-separated or LOW-HIGH (default 0-2)")
    sizes.add_argument("--lab-rollouts", action="store_true",
                       help="train and score each reproduction's lab-rollout model too (default: no)")
    sizes.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel workers (default: all)")
    add_executor(sizes, "this machine: process pools of --workers")
    sizes.add_argument("--reuse-data", type=Path,
                       help="another study's folder: its datasets, where the same, are linked, not simulated again")
    sizes.add_argument("--out", type=Path, required=True,
                       help="folder for platoons.json, platoons.png and each size's reproductions (resumed)")
    sizes.set_defaults(handler=platoons_command)


def robustness_command(args: argparse.Namespace) -> None:
    from qbot_lab.diagnosis.training.config import load_training_config
    from qbot_lab.errors import ConfigError
    from qbot_lab.study.reproduce import scale
    from qbot_lab.study.robustness import format_robustness, robustness

    if args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    seeds = whole_numbers(args.seeds, "--seeds", "training seed")
    suite = {axis: _numbers(getattr(args, name), f"--{name.replace('_', '-')}")
             for axis, name in (("lab.scale", "lab_scales"), ("fault.scale", "fault_scales"),
                                ("channel.scale", "channel_scales"))}
    chosen = replace(scale("quick"), training=load_training_config(args.training))
    start = time.perf_counter()
    with stage_bars() as progress:
        result = robustness(args.out, seeds, chosen, args.per_class, args.seed, args.workers, suite,
                            lab_rollouts=args.lab_rollouts, reuse=args.reuse_data,
                            say=lambda text: print(text, flush=True), progress=progress)
    print()
    print(format_robustness(result))
    print(f"\nthis call {time.perf_counter() - start:.0f} s; wrote {args.out}/robustness.json, robustness.png")


def platoons_command(args: argparse.Namespace) -> None:
    from qbot_lab.data.executors import make_executor
    from qbot_lab.errors import ConfigError
    from qbot_lab.study.platoons import format_platoons, platoons

    if args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    members, seeds = whole_numbers(args.members, "--members", "size"), whole_numbers(args.seeds, "--seeds", "seed")
    make_executor(args.executor, args.workers, args.scheduler)  # a bad engine choice: refused before any work
    start = time.perf_counter()
    with stage_bars() as progress:
        result = platoons(args.out, members, seeds, workers=args.workers, lab_rollouts=args.lab_rollouts,
                          executor=args.executor, scheduler=args.scheduler, reuse=args.reuse_data,
                          say=lambda text: print(text, flush=True), progress=progress)
    print()
    print(format_platoons(result))
    print(f"\nthis call {time.perf_counter() - start:.0f} s; wrote {args.out}/platoons.json, platoons.png")


def _numbers(text: str, name: str) -> list[float]:
    """Comma-separated numbers (``--lab-scales 1,1.5,2``)."""
    from qbot_lab.errors import ConfigError

    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise ConfigError(f"{name}: {text!r} is not a comma-separated list of numbers") from None


def open_set_command(args: argparse.Namespace) -> None:
    from qbot_lab.cli.args import load_datasets
    from qbot_lab.config import check_non_negative
    from qbot_lab.diagnosis.open_set import check_alpha
    from qbot_lab.errors import ConfigError
    from qbot_lab.study.open_set import format_open_set, open_set

    check_alpha(args.alpha)
    if args.lab_scale is not None:
        check_non_negative("--lab-scale", args.lab_scale)
    if args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    train = load_datasets([args.train])[0] if args.train else ()
    start = time.perf_counter()
    with stage_bars() as progress:
        result = open_set(args.model, args.out, [name for name in args.zoo.split(",") if name], args.per_class,
                          args.calibration_per_class, args.alpha, args.seed, args.workers, train, args.lab_scale,
                          args.commission_per_class, progress=progress)
    print(format_open_set(result))
    print(f"{time.perf_counter() - start:.0f} s; wrote {args.out}/open_set.json, open_set.md, open_set.png")


def closed_loop_command(args: argparse.Namespace) -> None:
    from qbot_lab.config import check_non_negative
    from qbot_lab.data.executors import make_executor
    from qbot_lab.errors import QbotLabError
    from qbot_lab.study.loop_comparison import closed_loop

    if args.workers < 1:
        raise QbotLabError(f"--workers must be at least 1, got {args.workers}")
    check_non_negative("--lab-scale", args.lab_scale)
    engine = make_executor(args.executor, args.workers, args.scheduler) if args.executor == "dask" else None
    closed_loop(args.model, args.out, per_class=args.per_class, seed=args.seed, hold=args.hold,
                latch=not args.no_latch, threads=args.workers, progress=print, executor=engine,
                zoo=[name for name in args.zoo.split(",") if name], lab_scale=args.lab_scale,
                detectors=args.detectors)
    if not args.no_video:
        from qbot_lab.viz.loop_video import example_video

        print("rendering the example video")
        example_video(args.model, args.seed, args.hold, args.out / "example.mp4", latch=not args.no_latch,
                      lab_scale=args.lab_scale, detectors=args.detectors)
    print(f"wrote {args.out}/closed_loop.json, spacing.png" + ("" if args.no_video else ", example.mp4"))


def switching_command(args: argparse.Namespace) -> None:
    from qbot_lab.study.switching import describe_segments, switching_experiment

    result = switching_experiment(args.model, args.seed, args.out, segment=args.segment)
    print("\n".join(describe_segments(result)))
    print(f"wrote {args.out}/switching.png, switching.json, switching_run.npz")


def reproduce_command(args: argparse.Namespace) -> None:
    from qbot_lab.errors import ConfigError
    from qbot_lab.study.reproduce import reproduce, scale
    from qbot_lab.study.sweep import describe_ladder
    from qbot_lab.study.switching import describe_segments

    if args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    start = time.perf_counter()
    with stage_bars() as progress:
        results = reproduce(args.out, scale(args.scale), args.seed, args.workers,
                            say=lambda text: print(text, flush=True), progress=progress, protocol=args.protocol,
                            ladder=args.ladder, lab_rollouts=args.lab_rollouts, detection=args.detection,
                            open_set=args.open_set, members=args.members, executor=args.executor,
                            scheduler=args.scheduler)
    for name in sorted(results["protocols"], key=lambda n: n != args.protocol):
        entry = results["protocols"][name]
        tier = {"lab": "lab-tier", "test": "design-tier"}[entry["held_out"]]
        print(f"\nTable 2, protocol {name!r} ({args.scale} scale, seed {args.seed}; trained on the design tier, "
              f"scored on {entry['methods']['q_svm']['total']} {tier} runs; the paper's figures on the right):\n")
        print(entry["table2"])
        if "dagger_lab_table" in entry:
            print("\n" + entry["dagger_lab_table"])
        if "detection" in entry:
            from qbot_lab.diagnosis.detection import format_detection

            print(f"\ndetection ({entry['detection']['dagger']['healthy_runs']} healthy {tier} runs, faults "
                  "beginning in 10-30 s; detectors calibrated on healthy design-tier runs):\n")
            print(format_detection(entry["detection"]))
    print("\nswitching-fault run (DAgger novice, online):")
    print("\n".join(describe_segments({"segments": results["switching"]})))
    stages = results["timings"]["stages_s"]
    print(f"\nstage times: {', '.join(f'{k} {v:.0f} s' for k, v in stages.items())}; "
          f"this call {time.perf_counter() - start:.0f} s")
    figures = ", ".join(sorted(p.name for p in (args.out / "figures").glob("*.png")))
    print(f"wrote {args.out}/results.json, table2.md, figures/ ({figures})")
    if "ladder" in results:
        print("\ndifficulty ladder (fixed model, 20 runs per class and value):")
        print("\n".join(describe_ladder(results["ladder"])))


def sweep_command(args: argparse.Namespace) -> None:
    from qbot_lab.cli.args import load_datasets
    from qbot_lab.data.executors import make_executor
    from qbot_lab.diagnosis.training.config import load_training_config
    from qbot_lab.errors import ConfigError
    from qbot_lab.sim.config import load_config
    from qbot_lab.study.axes import parse_values
    from qbot_lab.study.sweep import describe_sweep, sweep

    for name in ("per_class", "workers", "train_per_class"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    engine = make_executor(args.executor, args.workers, args.scheduler)  # a bad choice fails before any work
    values = parse_values(args.values)
    config = load_config(args.config) if args.config else None
    training = load_training_config(args.training) if args.retrain else None
    train_runs, _ = load_datasets([args.train])
    start = time.perf_counter()
    dask = args.executor == "dask"  # one cluster, reached first, for every dataset and retraining
    with stage_bars() as progress, engine if dask else contextlib.nullcontext():
        result = sweep(args.out, args.model, train_runs, args.axis, values, args.per_class, args.seed,
                       (lambda: engine) if dask else lambda: make_executor("process", args.workers), config=config,
                       retrain=args.retrain, training=training, train_per_class=args.train_per_class,
                       say=lambda text: print(text, flush=True), progress=progress,
                       train_executor=engine if dask else None)
    print()
    print(describe_sweep(result))
    if args.retrain:
        print(f"training cost: {sum(r['train_s'] + r['baseline_fit_s'] for r in result['runs']):.0f} s "
              f"over {len(result['runs'])} values")
    print(f"this call {time.perf_counter() - start:.0f} s; wrote {args.out}/sweep.json, sweep.png")
