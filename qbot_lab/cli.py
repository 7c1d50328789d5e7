"""The ``qbot-lab`` command line: parses, calls the library, prints. Bad input exits 2 with one line."""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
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
    from .dataset import DEFAULT_CLASSES
    from .faults import fault_names
    from .render import CAMERAS
    from .reproduce import SCALES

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

    data = commands.add_parser("dataset", help="generate a labelled dataset of runs (resumable)")
    data.add_argument("--per-class", type=int, required=True, help="runs per fault class")
    data.add_argument("--seed", type=_seed, default=0, help="dataset seed (default 0); run seeds derive from it")
    data.add_argument("--workers", type=int, default=1, help="parallel workers (default 1)")
    data.add_argument("--out", type=Path, required=True, help="dataset folder (created; resumed if unfinished)")
    data.add_argument("--config", type=Path, help="TOML file with configuration overrides")
    data.add_argument("--classes", default=",".join(DEFAULT_CLASSES),
                      help=f"comma-separated fault classes (default {','.join(DEFAULT_CLASSES)})")
    data.add_argument("--duration", type=_duration, help="run length in s (default: the configuration's, 50 s)")
    data.add_argument("--executor", choices=("process", "dask"), default="process",
                      help="local process pool (default) or a Dask cluster")
    data.add_argument("--scheduler", help="Dask scheduler address (default: a local cluster on 127.0.0.1)")
    data.add_argument("--chunk-size", type=int, default=32, help="runs simulated together per task (default 32)")
    data.set_defaults(handler=_dataset)

    expert = commands.add_parser("expert", help="fit the transmissibility experts and score them on held-out runs")
    expert.add_argument("--train", type=Path, required=True, help="training dataset folder")
    expert.add_argument("--test", type=Path, required=True, help="held-out dataset folder (other seeds)")
    expert.add_argument("--out", type=Path, help="write the results as JSON here")
    expert.add_argument("--window", type=int, default=100, help="residual-norm window w in samples (default 100)")
    expert.add_argument("--seed", type=_seed, default=0, help="seed of the validation split (default 0)")
    expert.set_defaults(handler=_expert)

    train = commands.add_parser("train", help="train the online novice from D0 with DAgger (resumable)")
    train.add_argument("--data", type=Path, nargs="+", required=True, help="D0 dataset folder(s) (qbot-lab dataset)")
    train.add_argument("--out", type=Path, required=True, help="model folder (created; resumed if unfinished)")
    train.add_argument("--config", type=Path, help="training TOML, e.g. training/quick.toml (default: quick)")
    train.add_argument("--max-per-class", type=int, help="use at most this many runs of each class (in manifest order)")
    train.set_defaults(handler=_train)

    evaluate = commands.add_parser("evaluate", help="score a trained model's experts and novices on a dataset")
    evaluate.add_argument("--model", type=Path, required=True, help="model folder (qbot-lab train)")
    evaluate.add_argument("--data", type=Path, nargs="+", required=True, help="dataset folder(s) to score on")
    evaluate.add_argument("--out", type=Path, help="write the results as JSON here")
    evaluate.set_defaults(handler=_evaluate)

    add = commands.add_parser("add-class", help="add a fault class to a trained model by continuing DAgger")
    add.add_argument("--model", type=Path, required=True, help="trained model folder")
    add.add_argument("--data", type=Path, required=True, help="dataset of the new class")
    add.add_argument("--old", type=Path, nargs="+", required=True, help="dataset(s) of the trained classes")
    add.add_argument("--old-runs", type=int, default=60, help="runs of the trained classes to use (default 60)")
    add.add_argument("--out", type=Path, required=True, help="folder for the extended model")
    add.add_argument("--config", type=Path, help="training TOML (epochs, rollouts) for the continued DAgger")
    add.set_defaults(handler=_add_class)

    switch = commands.add_parser("switching", help="the switching-fault experiment with a trained model")
    switch.add_argument("--model", type=Path, required=True, help="model folder (qbot-lab train)")
    switch.add_argument("--seed", type=_seed, default=0, help="run seed (default 0)")
    switch.add_argument("--segment", type=_duration, default=90.0, help="seconds per fault class (default 90)")
    switch.add_argument("--out", type=Path, required=True, help="folder for switching.json and switching.png")
    switch.set_defaults(handler=_switching)

    repro = commands.add_parser("reproduce", help="reproduce Table 2 and Figs. 8-12 end to end (resumable)")
    repro.add_argument("--scale", choices=SCALES, default="quick",
                       help="quick (minutes) or paper (the paper's sizes, about an hour here); default quick")
    repro.add_argument("--out", type=Path, default=Path("reproduction"),
                       help="output folder (default ./reproduction; resumed if unfinished)")
    repro.add_argument("--seed", type=_seed, default=0, help="seed of every stage (default 0)")
    repro.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                       help="parallel simulation workers (default: all cores); results do not depend on it")
    repro.set_defaults(handler=_reproduce)

    render = commands.add_parser("render", help="render a run file to an mp4 video (offscreen)")
    render.add_argument("run", type=Path, help="run file (.npz)")
    render.add_argument("--out", type=Path, required=True, help="video file (.mp4)")
    render.add_argument("--width", type=int, default=640, help="pixels (even; default 640)")
    render.add_argument("--height", type=int, default=480, help="pixels (even; default 480)")
    render.add_argument("--fps", type=_duration, default=30.0, help="frames per second of run time (default 30)")
    render.add_argument("--camera", choices=CAMERAS, default="track",
                        help="view; every one follows the robots and keeps all in frame (default track)")
    render.add_argument("--side-by-side", action="store_true",
                        help="show the speeds (and, with --model, the online residual norms) beside the video")
    render.add_argument("--model", type=Path, help="trained model folder whose DAgger novice's norms to plot")
    render.set_defaults(handler=_render)

    view = commands.add_parser("view", help="show a run in the browser (meshcat), served on 127.0.0.1 or as HTML")
    view.add_argument("run", type=Path, help="run file (.npz)")
    view.add_argument("--html", type=Path, help="write a self-contained HTML file here instead of serving")
    view.add_argument("--port", type=int, default=7000, help="port on 127.0.0.1 (default 7000; 0: any free one)")
    view.set_defaults(handler=_view)

    cav = commands.add_parser("cav", help="the paper's five-vehicle linear CAV platoon (Sections 3-7)")
    cav_commands = cav.add_subparsers(dest="cav_command", required=True, parser_class=_Parser)
    cav_data = cav_commands.add_parser("dataset", help="generate CAV runs in the dataset format (resumable)")
    cav_data.add_argument("--per-class", type=int, required=True, help="runs per fault class (paper: 2000)")
    cav_data.add_argument("--seed", type=_seed, default=0, help="dataset seed (default 0)")
    cav_data.add_argument("--out", type=Path, required=True, help="dataset folder")
    cav_data.add_argument("--classes", default="motor,fdi,delay", help="comma-separated classes")
    cav_data.add_argument("--workers", type=int, default=1, help="parallel workers (default 1)")
    cav_data.add_argument("--config", type=Path, help="TOML file with CAV configuration overrides")
    cav_data.set_defaults(handler=_cav_dataset)
    cav_ops = cav_commands.add_parser("operators", help="model-based transmissibility vs identified FIR operator")
    cav_ops.add_argument("--runs", type=int, default=200, help="noise-free FDI runs to identify from (default 200)")
    cav_ops.add_argument("--out", type=Path, required=True, help="folder for operators.json and operators.png")
    cav_ops.set_defaults(handler=_cav_operators)
    cav_ex = cav_commands.add_parser("example", help="Section 7's switching example, classified window by window")
    cav_ex.add_argument("--train", type=Path, required=True, help="CAV training dataset (for the expert)")
    cav_ex.add_argument("--model", type=Path, help="a model trained on CAV runs (qbot-lab train): adds its novice")
    cav_ex.add_argument("--seed", type=_seed, default=0, help="run seed (default 0)")
    cav_ex.add_argument("--out", type=Path, required=True, help="folder for example.json, example.png, run file")
    cav_ex.set_defaults(handler=_cav_example)

    verify = commands.add_parser("verify", help="check every run file of a dataset against its checksum")
    verify.add_argument("folder", type=Path, help="dataset folder")
    verify.set_defaults(handler=_verify)
    return parser


def _config(args: argparse.Namespace, **overrides):
    """The configuration from ``--config``, with ``--duration`` (and other given overrides) applied."""
    from .config import ExperimentConfig, load_config

    config = load_config(args.config) if args.config else ExperimentConfig()
    if args.duration is not None:
        overrides["sim"] = {"duration": args.duration}
    return config.replace(**overrides)


def _simulate(args: argparse.Namespace) -> None:
    from tqdm import tqdm

    from .experiment import simulate
    from .metrics import summary
    from .runs import check_writable, save_run

    config = _config(args, **({"fault": {"name": args.fault}} if args.fault else {}))
    out = check_writable(args.out)
    start = time.perf_counter()
    with tqdm(total=config.sim.samples - 1, unit="sample", desc="simulate", leave=False, disable=None) as bar:
        (run,) = simulate(config, [args.seed], robot_xml=args.robot, progress=bar.update)
    wall = time.perf_counter() - start
    save_run(run, out)
    print(summary(run))
    print(f"wall time {wall:.2f} s ({config.sim.duration / wall:.0f}x real time); saved {out}")


def _dataset(args: argparse.Namespace) -> None:


    from .dataset import DatasetSpec
    from .errors import ConfigError
    from .executors import make_executor

    if args.chunk_size < 1:
        raise ConfigError(f"--chunk-size must be at least 1, got {args.chunk_size}")
    spec = DatasetSpec(config=_config(args), classes=tuple(c.strip() for c in args.classes.split(",") if c.strip()),
                       per_class=args.per_class, seed=args.seed)
    executor = make_executor(args.executor, args.workers, args.scheduler)
    wall = _generate(args.out, spec, executor, args.chunk_size, "dataset")
    print(f"{spec.per_class * len(spec.classes)} runs ({', '.join(spec.classes)} x {spec.per_class}) in {args.out}; "
          f"manifest {args.out / 'manifest.json'}; {wall:.1f} s")


def _generate(out: Path, spec, executor, chunk_size: int, desc: str) -> float:
    """Generate (or finish) a dataset with a progress bar; SIGTERM stops it like Ctrl-C. Returns the wall time."""
    import signal

    from tqdm import tqdm

    from .dataset import generate

    signal.signal(signal.SIGTERM, signal.default_int_handler)
    start = time.perf_counter()
    with tqdm(unit="run", desc=desc, disable=None, smoothing=0.1) as bar:

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        generate(out, spec, executor, chunk_size=chunk_size, progress=progress)
    return time.perf_counter() - start


def _expert(args: argparse.Namespace) -> None:
    import json

    import numpy as np

    from .dataset import Dataset
    from .evaluation import format_scores
    from .offline import evaluate_experts
    from .runs import check_writable, write_bytes

    if args.window < 1:
        raise QbotLabError(f"--window must be at least 1, got {args.window}")
    out = check_writable(args.out) if args.out else None
    start = time.perf_counter()
    train, test = list(Dataset(args.train)), list(Dataset(args.test))
    load_s = time.perf_counter() - start
    results = evaluate_experts(train, test, window=args.window, rng=np.random.default_rng(args.seed))
    results.update(train=str(args.train), test=str(args.test), timings={**results["timings"], "load_s": load_s})
    print(f"training runs {len(train)} ({args.train}), held-out runs {len(test)} ({args.test}), window {args.window}")
    print("\neach addition of the extended expert, on validation runs held out of the training set:")
    for row in results["ablation_on_validation"]:
        print(f"  {row['candidate']:<36} accuracy {100 * row['accuracy']:5.1f} %   mean log-margin "
              f"{row['mean_margin']:+.2f}")
    orders = ", ".join(f"{k}: d={v['d']} r={v['r']}" for k, v in results["orders"].items())
    print(f"FIR orders chosen by validation: {orders}\n")
    print(format_scores({key: results[key] for key in ("transmissibility", "transmissibility_extended")}))
    t = results["timings"]
    print(f"\nfit on {len(train)} runs: {t['transmissibility_fit_s']:.2f} s (paper), "
          f"{t['transmissibility_extended_fit_s']:.2f} s (extended); classify {len(test)} runs: "
          f"{t['transmissibility_classify_s']:.2f} s, {t['transmissibility_extended_classify_s']:.2f} s; "
          f"order selection {t['selection_and_fit_s']:.1f} s")
    if out is not None:
        write_bytes(out, json.dumps(results, indent=1, sort_keys=True).encode())
        print(f"wrote {out}")


def _load_datasets(folders, max_per_class: int | None = None):
    """Runs of one or more dataset folders (at most ``max_per_class`` of each class), and the first one's
    experiment configuration."""
    from collections import Counter

    from .dataset import Dataset

    datasets = [Dataset(folder) for folder in folders]
    taken: Counter = Counter()
    runs = []
    for dataset in datasets:
        for i, label in enumerate(dataset.labels):
            if max_per_class is None or taken[label] < max_per_class:
                runs.append(dataset.run(i))
                taken[label] += 1
    return runs, datasets[0].config


def _train(args: argparse.Namespace) -> None:
    from .dagger import load_training_config, train

    settings = load_training_config(args.config)
    runs, config = _load_datasets(args.data, args.max_per_class)
    log = train(runs, config, args.out, settings, progress=lambda text: print(text, flush=True))
    last = log["epochs"][-1]
    print(f"model in {args.out}: D0 {len(runs)} runs, {len(log['epochs']) - 1} DAgger epochs, validation accuracy "
          f"{100 * last['validation']['accuracy']:.1f} %, per-sample agreement with the expert "
          f"{100 * last['validation']['sample_agreement']:.1f} %; {log['wall_s']:.0f} s, "
          f"{log['network_sample_updates']:.3g} network-sample updates")


def _add_class(args: argparse.Namespace) -> None:
    import numpy as np

    from .dagger import add_class, load_training_config

    settings = load_training_config(args.config)
    new, config = _load_datasets([args.data])
    old, _ = _load_datasets(args.old)
    pick = np.random.default_rng(settings.seed).permutation(len(old))[: args.old_runs]
    log = add_class(args.model, new, [old[i] for i in sorted(pick)], config, args.out, settings,
                    progress=lambda text: print(text, flush=True))
    last = log["epochs"][-1]
    print(f"model with {', '.join(log['classes'])} in {args.out}: validation accuracy "
          f"{100 * last['validation']['accuracy']:.1f} %; {log['wall_s']:.0f} s, "
          f"{log['network_sample_updates']:.3g} network-sample updates")


def _evaluate(args: argparse.Namespace) -> None:
    import json

    from .evaluation import format_scores
    from .models import evaluate_model
    from .runs import check_writable, write_bytes

    out = check_writable(args.out) if args.out else None
    runs, _ = _load_datasets(args.data)
    results = evaluate_model(args.model, runs)
    print(f"{len(runs)} runs of {', '.join(map(str, args.data))}, model {args.model}")
    print(format_scores(results["methods"]))
    if out is not None:
        write_bytes(out, json.dumps(results, indent=1, sort_keys=True).encode())
        print(f"wrote {out}")


def _switching(args: argparse.Namespace) -> None:
    from .switching import describe_segments, switching_experiment

    result = switching_experiment(args.model, args.seed, args.out, segment=args.segment)
    print("\n".join(describe_segments(result)))
    print(f"wrote {args.out}/switching.png, switching.json, switching_run.npz")


def _reproduce(args: argparse.Namespace) -> None:
    import signal

    from tqdm import tqdm

    from .errors import ConfigError
    from .reproduce import reproduce, scale
    from .switching import describe_segments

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
                            say=lambda text: print(text, flush=True), progress=progress)
    finally:
        for bar in bars.values():
            bar.close()
    print(f"\nTable 2 reproduced ({args.scale} scale, seed {args.seed}; {results['methods']['q_svm']['total']} "
          "held-out runs; the paper's figures on the right):\n")
    print(results["table2"])
    print("\nswitching-fault run (DAgger novice, online):")
    print("\n".join(describe_segments({"segments": results["switching"]})))
    stages = results["timings"]["stages_s"]
    print(f"\nstage times: {', '.join(f'{k} {v:.0f} s' for k, v in stages.items())}; "
          f"this call {time.perf_counter() - start:.0f} s")
    figures = ", ".join(sorted(p.name for p in (args.out / "figures").glob("*.png")))
    print(f"wrote {args.out}/results.json, table2.md, figures/ ({figures})")


def _render(args: argparse.Namespace) -> None:
    import numpy as np
    from tqdm import tqdm

    from .render import PlotPanel, RunRenderer, write_video
    from .runs import check_writable, load_run

    run = load_run(args.run)
    out = check_writable(args.out)
    if args.model is not None and not args.side_by_side:
        raise QbotLabError("--model only applies with --side-by-side")
    renderer = RunRenderer(run, args.width, args.height, args.fps, args.camera)
    frames = (renderer.frame(k) for k in range(renderer.frames))
    width = args.width
    if args.side_by_side:
        from .novice import Novice

        novice = Novice.load(args.model)[0] if args.model is not None else None
        panel = PlotPanel(run, args.width, args.height, novice)
        frames = (np.hstack([frame, panel.at(t)]) for frame, t in zip(frames, renderer.replay.times))
        width = 2 * args.width
    start = time.perf_counter()
    try:
        with tqdm(total=renderer.frames, unit="frame", desc="render", disable=None, leave=False) as bar:
            codec = write_video(frames, renderer.frames, out, width, args.height, args.fps, progress=bar.update)
    finally:
        renderer.close()
    wall = time.perf_counter() - start
    print(f"{renderer.frames} frames of {width}x{args.height} at {args.fps:g} fps ({codec}) in {wall:.1f} s "
          f"({renderer.frames / wall:.0f} frames/s); saved {out}")


def _view(args: argparse.Namespace) -> None:
    from .runs import check_writable, load_run
    from .viewer import run_html, serve, write_html

    run = load_run(args.run)
    if args.html is not None:
        write_html(run, check_writable(args.html))
        print(f"wrote {args.html} (self-contained; open it in a browser)")
        return
    if not 0 <= args.port <= 65535:
        raise QbotLabError(f"--port must be between 0 and 65535, got {args.port}")
    server = serve(run_html(run, title=args.run.name), args.port)
    host, port = server.server_address[:2]
    print(f"serving {args.run} at http://{host}:{port}/ (this machine only); Ctrl-C stops", flush=True)
    try:
        threading.Event().wait()
    finally:
        server.shutdown()


def _cav_config(path: Path | None):
    from .config import read_toml
    from .platforms import config_from_mapping

    return config_from_mapping(read_toml(path) if path else {}, "cav")


def _cav_dataset(args: argparse.Namespace) -> None:
    from .dataset import DatasetSpec
    from .executors import make_executor

    spec = DatasetSpec(config=_cav_config(args.config), per_class=args.per_class, seed=args.seed,
                       classes=tuple(c.strip() for c in args.classes.split(",") if c.strip()))
    wall = _generate(args.out, spec, make_executor("process", args.workers), 500, "cav dataset")
    runs = args.per_class * len(spec.classes)
    print(f"{runs} CAV runs ({', '.join(spec.classes)} x {args.per_class}) in {args.out}: {wall:.1f} s "
          f"({runs / wall:.0f} runs/s)")


def _cav_operators(args: argparse.Namespace) -> None:
    import json

    from .cav.config import CAVConfig
    from .cav.example import operator_check, plot_operator_check
    from .runs import write_bytes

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


def _cav_example(args: argparse.Namespace) -> None:
    from .cav.example import run_example

    results = run_example(args.train, args.model, args.seed, args.out)
    for name, result in results.items():
        parts = ", ".join(f"{s['class']} at {s['location']} {100 * s['accuracy']:.1f} %" for s in result["segments"])
        print(f"{name}: lowest residual = emulated fault in {100 * result['window_accuracy']:.1f} % of "
              f"{result['windows']} windows ({parts})")
    figures = ", ".join(sorted(p.name for p in args.out.glob("*.png")))
    print(f"wrote {args.out}/example.json, example_run.npz, {figures}")


def _verify(args: argparse.Namespace) -> None:
    from collections import Counter

    from .dataset import Dataset

    dataset = Dataset(args.folder)
    dataset.verify()
    counts = ", ".join(f"{label} {n}" for label, n in Counter(dataset.labels).items())
    print(f"{args.folder}: {len(dataset)} runs ({counts}), every checksum valid")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``qbot-lab`` console script; returns the exit code."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        args.handler(args)
    except QbotLabError as exc:
        print(f"qbot-lab {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into a pager or head that closed early
        return 0
    except KeyboardInterrupt:
        if args.command == "view":
            return 0
        kept = {"dataset": "finished runs are kept: run the same command to resume",
                "reproduce": "finished stages are kept: run the same command to resume"}.get(args.command,
                                                                                         "nothing was written")
        print(f"qbot-lab {args.command}: interrupted; {kept}", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
