"""``qbot-lab expert``, ``train``, ``evaluate``, ``classify``, ``detect`` and ``add-class``: the classifiers."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from qbot_lab.cli.args import add_executor, load_datasets, seed
from qbot_lab.errors import QbotLabError


def register(commands) -> None:
    """Add this group's commands to the ``qbot-lab`` subparsers."""
    from qbot_lab.diagnosis.detection import DETECTOR_SETS

    expert = commands.add_parser("expert", help="fit the transmissibility experts and score them on held-out runs")
    expert.add_argument("--train", type=Path, required=True, help="training dataset folder")
    expert.add_argument("--test", type=Path, required=True, help="held-out dataset folder (other seeds)")
    expert.add_argument("--out", type=Path, help="write the results as JSON here")
    expert.add_argument("--window", type=int, default=100, help="residual-norm window w in samples (default 100)")
    expert.add_argument("--seed", type=seed, default=0, help="seed of the validation split (default 0)")
    expert.set_defaults(handler=expert_command)

    train = commands.add_parser("train", help="train the online novice from D0 with DAgger (resumable)")
    train.add_argument("--data", type=Path, nargs="+", required=True, help="D0 dataset folder(s) (qbot-lab dataset)")
    train.add_argument("--out", type=Path, required=True, help="model folder (created; resumed if unfinished)")
    train.add_argument("--config", help="training preset (quick, paper, lab: quick with DAgger's rollouts from the "
                       "lab tier, cav) or TOML file (default: quick)")
    train.add_argument("--max-per-class", type=int, help="use at most this many runs of each class (in manifest order)")
    train.add_argument("--workers", type=int, default=2,
                       help="MuJoCo threads of the rollouts and validation runs here, or Dask workers of a local "
                            "cluster (default 2); the model does not depend on it")
    add_executor(train, "this process, on --workers MuJoCo threads")
    train.set_defaults(handler=train_command)

    evaluate = commands.add_parser("evaluate", help="score a trained model's experts and novices on a dataset")
    evaluate.add_argument("--model", type=Path, required=True, help="model folder (qbot-lab train)")
    evaluate.add_argument("--data", type=Path, nargs="+", required=True, help="dataset folder(s) to score on")
    evaluate.add_argument("--out", type=Path, help="write the results as JSON here")
    evaluate.add_argument("--roc", type=Path, help="with a calibrated detector and healthy runs among the data: the "
                          "detection statistic's ROC per method and fault class, as a PNG here")
    evaluate.set_defaults(handler=evaluate_command)

    classify = commands.add_parser("classify", help="decide unlabelled runs (an imported recording): class, member "
                                   "and, with a calibrated detector, the alarm time")
    classify.add_argument("--model", type=Path, required=True, help="model folder (qbot-lab train)")
    classify.add_argument("--data", type=Path, nargs="+", required=True, help="dataset folder(s) (qbot-lab import)")
    classify.add_argument("--method", default="dagger", help="which classifier decides (default dagger, the online "
                          "novice; transmissibility_extended: the offline expert)")
    classify.add_argument("--detectors", choices=DETECTOR_SETS, default="training",
                          help="with calibrated detectors, the set that raises the alarm: calibrated on the training "
                               "tier (default), commissioned on healthy runs of the robots or adapted on unlabelled "
                               "ones (qbot-lab detect --commission / --adapt)")
    classify.add_argument("--out", type=Path, help="write the decisions as JSON here")
    classify.set_defaults(handler=classify_command)

    detect = commands.add_parser("detect", help="calibrate a model's fault detectors to a false-alarm rate on "
                                 "healthy runs of its training tier (detection.json)")
    detect.add_argument("--model", type=Path, required=True, help="model folder (qbot-lab train)")
    detect.add_argument("--runs", type=int, default=100,
                        help="healthy training-tier runs simulated to calibrate on (default 100, at least 10)")
    detect.add_argument("--rate", type=float, default=0.1,
                        help="false alarms per hour of platoon operation, in (0, 1) (default 0.1)")
    detect.add_argument("--hold", type=int, default=5,
                        help="samples the statistic must stay above its threshold before an alarm (default 5)")
    detect.add_argument("--seed", type=seed, default=0, help="seed of the calibration runs (default 0)")
    detect.add_argument("--commission", type=Path,
                        help="a dataset of 10 healthy runs of the robots themselves (the lab tier): "
                             "calibrated again on them alone, reported as a row of its own")
    detect.add_argument("--adapt", type=Path,
                        help="a dataset of at least 10 runs of the robots themselves, faulty or healthy (labels are "
                             "not read): the threshold adapted to them, in each run every robot but the one furthest "
                             "above its usual level counted healthy, reported as a row of its own")
    detect.add_argument("--unknown", type=float, metavar="ALPHA",
                        help="also calibrate the online novices' unknown answer (unknown.json) to answer unknown on "
                             "this share of known faults, in (0, 1), on training-tier runs of the known classes")
    detect.add_argument("--unknown-per-class", type=int, default=100,
                        help="with --unknown: training-tier runs per known class it is calibrated on (default 100)")
    detect.add_argument("--evidence", type=float, default=2.0,
                        help="with --unknown: seconds after the alarm the online answer judges (default 2, the "
                             "closed loop's hold)")
    detect.set_defaults(handler=detect_command)

    add = commands.add_parser("add-class", help="add a fault class to a trained model by continuing DAgger")
    add.add_argument("--model", type=Path, required=True, help="trained model folder")
    add.add_argument("--data", type=Path, required=True, help="dataset of the new class")
    add.add_argument("--old", type=Path, nargs="+", required=True, help="dataset(s) of the trained classes")
    add.add_argument("--old-runs", type=int, default=60, help="runs of the trained classes to use (default 60)")
    add.add_argument("--out", type=Path, required=True, help="folder for the extended model")
    add.add_argument("--config", help="training preset or TOML (epochs, rollouts) for the continued DAgger")
    add.set_defaults(handler=add_class_command)


def _validation_line(row: dict, worst: bool = True) -> str:
    """One validation row of :func:`~qbot_lab.diagnosis.expert.selection.select`: its accuracy and margins, or
    why it was refused."""
    if "error" in row:
        return f"  {row['candidate']:<36} refused: {row['error']}"
    line = f"  {row['candidate']:<36} accuracy {100 * row['accuracy']:5.1f} %   mean log-margin "
    line += f"{row['mean_margin']:+.2f}"
    return line + (f", worst {row['worst_margin']:+.2f}" if worst else "")


def expert_command(args: argparse.Namespace) -> None:
    import json

    import numpy as np

    from qbot_lab.data.dataset import Dataset
    from qbot_lab.diagnosis.expert.fitting import evaluate_experts
    from qbot_lab.diagnosis.scoring import format_scores
    from qbot_lab.runs import check_writable, write_bytes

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
        print(_validation_line(row, worst=False))
    for row in results["order_search"]["transmissibility_extended"]:
        if row["candidate"].startswith("rational"):
            print(_validation_line(row))
    orders = ", ".join(f"{k}: " + " ".join(f"{name}={value}" for name, value in v.items() if name != "healthy_relation")
                       for k, v in results["orders"].items())
    print(f"orders chosen by validation: {orders}\n")
    print(format_scores({key: results[key] for key in ("transmissibility", "transmissibility_extended")}))
    t = results["timings"]
    print(f"\nfit on {len(train)} runs: {t['transmissibility_fit_s']:.2f} s (paper), "
          f"{t['transmissibility_extended_fit_s']:.2f} s (extended); classify {len(test)} runs: "
          f"{t['transmissibility_classify_s']:.2f} s, {t['transmissibility_extended_classify_s']:.2f} s; "
          f"order selection {t['selection_and_fit_s']:.1f} s")
    if out is not None:
        write_bytes(out, json.dumps(results, indent=1, sort_keys=True).encode())
        print(f"wrote {out}")


def train_command(args: argparse.Namespace) -> None:
    from qbot_lab.diagnosis.training.dagger import train
    from qbot_lab.diagnosis.training.config import load_training_config

    from qbot_lab.data.executors import make_executor

    if args.workers < 1:
        raise QbotLabError(f"--workers must be at least 1, got {args.workers}")
    settings = load_training_config(args.config)
    engine = make_executor(args.executor, args.workers, args.scheduler) if args.executor == "dask" else None
    runs, config = load_datasets(args.data, args.max_per_class)
    log = train(runs, config, args.out, settings, progress=lambda text: print(text, flush=True),
                threads=args.workers, executor=engine).log
    final = (log["averaged"] or log["epochs"][-1])["validation"]  # the final novice's: an average's, or the last's
    print(f"model in {args.out}: D0 {len(runs)} runs, {len(log['epochs']) - 1} DAgger epochs, validation accuracy "
          f"{100 * final['accuracy']:.1f} %, per-sample agreement with the expert "
          f"{100 * final['sample_agreement']:.1f} %; {log['wall_s']:.0f} s, "
          f"{log['network_sample_updates']:.3g} network-sample updates")


def detect_command(args: argparse.Namespace) -> None:
    from qbot_lab.diagnosis.detection import calibrate_methods, calibration_runs, check_rate, healthy_runs
    from qbot_lab.diagnosis.models import check_compatible, load_model, write_detection
    from qbot_lab.diagnosis.novice.online import calibrate_online_rejector
    from qbot_lab.diagnosis.open_set import UNKNOWN_FILE, check_alpha, write_rejectors
    from qbot_lab.study.open_set import smallest_calibration

    check_rate(args.rate)
    if args.hold < 1:
        raise QbotLabError(f"--hold must be at least 1 sample, got {args.hold}")
    if args.runs < 10:
        raise QbotLabError(f"--runs must be at least 10 healthy runs, got {args.runs}")
    model = load_model(args.model)
    commissioned = None
    if args.commission is not None:  # checked before the calibration runs are simulated
        lab, _ = load_datasets([args.commission])
        # at most 10 runs of the robots are allowed, and a calibration takes at least 10
        if len(lab) != 10 or any(run.label != "none" for run in lab):
            raise QbotLabError(f"--commission takes 10 healthy runs (class none); {args.commission} holds "
                               f"{len(lab)} runs of {', '.join(sorted({run.label for run in lab}))}")
    adapted = None
    if args.adapt is not None:
        own, own_config = load_datasets([args.adapt])
        check_compatible(model, own_config, args.adapt)
        if len(own) < 10:
            raise QbotLabError(f"--adapt takes at least 10 runs of the robots; {args.adapt} holds {len(own)}")
    if args.unknown is not None:
        check_alpha(args.unknown)
        evidence = int(round(args.evidence / model.config.sim.sample_time))
        if not args.evidence > 0 or args.unknown_per_class < smallest_calibration(args.unknown):
            raise QbotLabError(f"--evidence must be above 0 s and --unknown-per-class at least "
                               f"{smallest_calibration(args.unknown)} for alpha {args.unknown:g}")
    runs = healthy_runs(model.config, args.runs, args.seed)
    detectors = calibrate_methods(model.classifiers, runs, args.rate, args.hold)
    if args.commission is not None:
        commissioned = calibrate_methods(model.classifiers, lab, args.rate, args.hold)
    if args.adapt is not None:
        adapted = calibrate_methods(model.classifiers, own, args.rate, args.hold, unlabelled=True)
    rejectors = {}
    if args.unknown is not None:
        known = [run for label in model.classes_
                 for run in calibration_runs(model.config, label, args.unknown_per_class, args.seed)]
        rejectors = {method: calibrate_online_rejector(model[method], known, detectors[method], evidence,
                                                       args.unknown) for method in ("novice_d0", "dagger")}
    about = {"tier": "training", "runs": len(runs), "seed": args.seed, "rate_per_hour": args.rate,
             "hold": args.hold, "commission": str(args.commission) if commissioned else None,
             "adapt": str(args.adapt) if adapted else None}
    write_detection(args.model, detectors, about, commissioned, adapted)
    if rejectors:
        write_rejectors(args.model, rejectors, {"tier": "training", "alpha": args.unknown, "evidence": evidence,
                                                "per_class": args.unknown_per_class, "seed": args.seed})
        print(f"wrote {args.model / UNKNOWN_FILE}: unknown on {args.unknown:g} of known faults, judged on the "
              f"{evidence} samples after the alarm")
    elif (args.model / UNKNOWN_FILE).exists():  # judged on the alarms of the detectors just replaced
        (args.model / UNKNOWN_FILE).unlink()
        print(f"removed {args.model / UNKNOWN_FILE}: calibrated on the detectors replaced (add --unknown)")
    for name, found in (("training tier", detectors), ("commissioned", commissioned or {}),
                        ("adapted", adapted or {})):
        for method, detector in found.items():
            own = "" if detector.weights is None else \
                f" (per robot: {', '.join(f'{detector.threshold / w:.3f}' for w in detector.weights)})"
            print(f"{name:>13} {method:<26} threshold {detector.threshold:7.3f}{own}  (healthy maxima: largest "
                  f"{detector.largest:.3f} of {detector.runs}, runs of {detector.run_s:.0f} s)")
    print(f"wrote {args.model / 'detection.json'}: {args.rate:g} false alarms per hour, held {args.hold} samples")


def add_class_command(args: argparse.Namespace) -> None:
    import numpy as np

    from qbot_lab.diagnosis.training.add_class import add_class
    from qbot_lab.diagnosis.training.config import load_training_config

    settings = load_training_config(args.config)
    new, config = load_datasets([args.data])
    old, _ = load_datasets(args.old)
    pick = np.random.default_rng(settings.seed).permutation(len(old))[: args.old_runs]
    log = add_class(args.model, new, [old[i] for i in sorted(pick)], config, args.out, settings,
                    progress=lambda text: print(text, flush=True))
    final = (log["averaged"] or log["epochs"][-1])["validation"]
    print(f"model with {', '.join(log['classes'])} in {args.out}: validation accuracy "
          f"{100 * final['accuracy']:.1f} %; {log['wall_s']:.0f} s, "
          f"{log['network_sample_updates']:.3g} network-sample updates")


def evaluate_command(args: argparse.Namespace) -> None:
    import json

    from qbot_lab.diagnosis.detection import format_detection
    from qbot_lab.diagnosis.models import evaluate_model
    from qbot_lab.diagnosis.scoring import format_scores
    from qbot_lab.runs import check_writable, write_bytes

    out = check_writable(args.out) if args.out else None
    roc = check_writable(args.roc) if args.roc else None
    runs, _ = load_datasets(args.data)
    results = evaluate_model(args.model, runs)
    if roc is not None and "detection" not in results:
        raise QbotLabError("--roc needs a model with a calibrated detector (qbot-lab detect)")
    print(f"{len(runs)} runs of {', '.join(map(str, args.data))}, model {args.model}")
    print(format_scores(results["methods"]))
    for key, title in (("detection", "calibrated on healthy training-tier runs"),
                       ("detection_commissioned", "commissioned on healthy runs of the robots"),
                       ("detection_adapted", "adapted on unlabelled runs of the robots")):
        if key in results:
            print(f"\ndetection, {title}:")
            print(format_detection(results[key]))
    if roc is not None:
        from qbot_lab.diagnosis.detection import plot_roc

        plot_roc(results["detection"], roc)
        print(f"wrote {roc}")
    if out is not None:
        write_bytes(out, json.dumps(results, indent=1, sort_keys=True).encode())
        print(f"wrote {out}")


def classify_command(args: argparse.Namespace) -> None:
    import json

    from qbot_lab.data.dataset import Dataset
    from qbot_lab.diagnosis.models import check_compatible, load_model
    from qbot_lab.runs import check_writable, write_bytes

    out = check_writable(args.out) if args.out else None
    model = load_model(args.model).using(args.detectors)
    rows = []
    for folder in args.data:
        dataset = Dataset(folder)
        check_compatible(model, dataset.config, folder)
        for i, entry in enumerate(dataset.entries):
            answer = model.classify(dataset.run(i), args.method)
            rows.append({"data": str(folder), "file": entry["file"], "label": entry["label"], **answer})
    alarms = f", {args.detectors} detectors" if model.detectors else ""
    print(f"{len(rows)} runs, model {args.model}, method {args.method}{alarms}")
    width = max(len(r["file"]) for r in rows)
    print(f"{'run':<{width}}  {'decision':<14} {'alarm (s)':>9}  label")
    for r in rows:
        decision = r["class"] if r["member"] is None else f"{r['class']}@{r['member']}"
        alarm = "-" if r["alarm_s"] is None else f"{r['alarm_s']:.1f}"
        print(f"{r['file']:<{width}}  {decision:<14} {alarm:>9}  {r['label']}")
    if out is not None:
        data = {"kind": "qbot_lab.decisions", "model": str(args.model), "method": args.method,
                "detectors": args.detectors if model.detectors else None, "runs": rows}
        write_bytes(out, json.dumps(data, indent=1).encode())
        print(f"wrote {out}")
