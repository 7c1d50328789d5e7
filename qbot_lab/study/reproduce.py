"""The paper's experimental result (Section 9, Table 2, Figs. 8-12) reproduced on the simulated testbed.

The paper trained every classifier on its simulation and scored them on runs recorded from the real robots.
Here the design tier plays the simulation and the lab tier (``presets/lab.toml``) the robots: every labelled fit
(D0, the validation runs, the experts' and the baselines' fits) comes from the design tier; DAgger's rollouts,
labelled by the expert alone from their measured speeds, come from the tier the training names (the quick
preset: a randomised tier, the design tier and the lab tier at 0.5-2 times its departures; the paper preset: the
design tier); and two sets of held-out runs, from seeds of their own, score the same classifiers under two
protocols:

- ``paper``: 40 lab-tier runs per class (the paper's protocol, and the default table);
- ``same``: 40 design-tier runs per class (trained and scored on one simulator).

A second model, trained the same way but with DAgger's rollouts from the lab tier alone (``rollout_tier =
"lab"``), shows what the rollouts' tier does; its novices before and after DAgger are scored under both protocols
too. It is this project's addition, not the paper's, and it doubles DAgger's rollouts and training: either scale
trains it only when asked (``lab_rollouts``), and a later call that asks for it adds it to the same folder.

One call runs every stage in turn, each reading the previous stages' files, and records each stage as it
finishes, so an interrupted reproduction resumes from the first unfinished stage (and the dataset and training
stages resume inside themselves)::

    DIR/stages.json          what was asked (scale, seed, protocol) and the stages finished, with their wall times
    DIR/data/train           training runs (D0), design tier
    DIR/data/test, data/lab  held-out runs of the design and of the lab tier, from seeds disjoint from D0's
    DIR/model/               experts, novice before and after DAgger, DAgger log and plot (qbot-lab train)
    DIR/model_lab/           the same with DAgger's rollouts from the lab tier alone (it starts from model/'s D0 stage;
                             with two workers or more, both train at once: diagnosis/training/side_by_side.py); made
                             only with lab_rollouts
    DIR/evaluation.json      per protocol: every method's per-class k/n, confusion, per-run decisions and norms
    DIR/switching/           the switching-fault run, its online decisions and Fig. 10
    DIR/figures/             Figs. 8, 9, 11, 12, confusion matrices, DAgger progress, the transfer's cost
    DIR/results.json, table2.md

The same scale and seed give the same tables, whatever the number of workers.
"""

from __future__ import annotations

import json
import platform
import shutil
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from qbot_lab import __version__
from qbot_lab.config import to_mapping
from qbot_lab.diagnosis.training.config import TrainingConfig, load_training_config
from qbot_lab.errors import QbotLabError
from qbot_lab.folders import claim_folder
from qbot_lab.runs import write_bytes
from qbot_lab.sim.config import MAX_ROBOTS, ExperimentConfig, lab_tier, with_members

__all__ = ["Scale", "scale", "SCALES", "STAGES", "PROTOCOLS", "reproduce", "ReproductionError"]

#: The stages in order (``ladder``, ``detection`` and ``open_set`` only when asked for).
STAGES = ("train_data", "test_data", "lab_data", "model", "model_lab", "evaluation", "switching", "ladder",
          "detection", "open_set", "report")
#: With ``detection``: when the held-out faults begin (s), drawn per run, and how many healthy runs a protocol's
#: held-out set has beside them, per held-out fault run of a class.
DETECTION_ONSET = (10.0, 30.0)
DETECTION_HEALTHY = 5
#: With ``open_set``: training-tier runs per known class its unknown answer is calibrated on, and lab-tier runs
#: per known class the paper protocol's is commissioned on (at 40 held-out runs per class; in proportion to them
#: at other scales, never fewer than the alpha needs).
OPEN_SET_CALIBRATION = 100
OPEN_SET_COMMISSION = 50
#: With ``open_set``: the share of known runs its unknown answer may take.
OPEN_SET_ALPHA = 0.02
SCALES = ("quick", "paper")
#: Where each protocol's held-out runs come from (the dataset folder under ``DIR/data``).
PROTOCOLS = {"paper": "lab", "same": "test"}
_STATE = "stages.json"


class ReproductionError(QbotLabError):
    """A reproduction folder that cannot be used as asked."""


@dataclass(frozen=True)
class Scale:
    """How big a reproduction is: D0 runs per class, held-out runs per class, training, switching segment (s),
    the held-out runs per class of each value of the difficulty ladder (``--ladder``), and whether the lab-rollout
    model is trained unless told otherwise (not part of what a folder was asked for: it may be added later)."""

    name: str
    train_per_class: int
    test_per_class: int = 40
    training: TrainingConfig = field(default_factory=TrainingConfig)
    switching_segment: float = 90.0
    ladder_per_class: int = 20
    lab_rollouts: bool = False


def scale(name: str) -> Scale:
    """``quick`` (D0 of 100 runs per class, ``training/quick.toml``) or ``paper`` (the paper's D0 of 2000 runs per
    class, K_e = 40 x K_r = 100), each the main model alone unless the lab-rollout model is asked for; what each
    takes is in ``docs/benchmarks.md``."""
    from qbot_lab.paths import training_preset

    sizes = {"quick": 100, "paper": 2000}
    if name not in sizes:
        raise ReproductionError(f"unknown scale {name!r}; known: {', '.join(SCALES)}")
    return Scale(name, sizes[name], training=load_training_config(training_preset(name)))


_named = scale  # for reproduce(), whose argument of that name may be a scale's name


def scale_defaults() -> dict[str, Any]:
    """What a folder's saved ``scale`` lacking a later training setting ran with: that setting's default (the
    ``defaults`` of :func:`~qbot_lab.folders.claim_folder` for the jobs that keep a :class:`Scale`)."""
    return {"scale": {"training": asdict(TrainingConfig())}}


class _Stages:
    """``DIR/stages.json``: the reproduction asked for and the stages finished (atomically rewritten)."""

    def __init__(self, out: Path, wanted: dict[str, Any]):
        self.path = out / _STATE
        saved = claim_folder(out, _STATE, wanted, "reproduction", ReproductionError,
                             differs="other settings: another scale, seed, protocol or configuration",
                             defaults=scale_defaults())
        try:
            self.done = {} if saved is None else dict(saved["done"])
        except (KeyError, TypeError, ValueError):
            raise ReproductionError(f"{self.path} is unreadable (no finished stages); choose another --out") from None
        self.wanted = wanted
        self._save()

    def _save(self) -> None:
        write_bytes(self.path, json.dumps({"asked": self.wanted, "done": self.done}, indent=1).encode())

    def run(self, name: str, work: Callable[[], None], say: Callable[[str], None]) -> None:
        if name in self.done:
            say(f"[{name}] finished earlier ({self.done[name]:.0f} s): kept")
            return
        say(f"[{name}] ...")
        start = time.perf_counter()
        work()
        self.finished(name, time.perf_counter() - start, say)

    def run_together(self, names: tuple[str, ...], work: Callable[[Callable[[str], None]], None],
                     say: Callable[[str], None]) -> None:
        """Stages ``names`` at once: ``work(finished)`` calls ``finished(name)`` as each ends; each one's time
        counts from their common start."""
        say(f"[{', '.join(names)}] ...")
        start = time.perf_counter()
        work(lambda name: self.finished(name, time.perf_counter() - start, say))

    def finished(self, name: str, seconds: float, say: Callable[[str], None]) -> None:
        """Record stage ``name`` as done in ``seconds``."""
        self.done[name] = seconds
        self._save()
        say(f"[{name}] done in {seconds:.1f} s")


def _versions() -> dict[str, str]:
    from importlib.metadata import version

    versions = {"qbot_lab": __version__, "python": platform.python_version()}
    for package in ("mujoco", "numpy", "scipy", "torch", "scikit-learn"):
        versions[package] = version(package)
    return versions


def reproduce(out: Path, scale: Scale | str = "quick", seed: int = 0, workers: int = 1,
              say: Callable[[str], None] | None = None,
              progress: Callable[[str, int, int], None] | None = None, protocol: str = "paper",
              ladder: bool = False, lab_rollouts: bool | None = None, detection: bool = False,
              open_set: bool = False, datasets_from: Path | None = None, members: int = 3,
              executor: str = "process", scheduler: str | None = None) -> dict[str, Any]:
    """Run (or finish) the reproduction of ``scale`` with ``seed`` in folder ``out``; returns ``results.json``'s
    content, whose top-level table is ``protocol``'s (``paper``: scored on the lab tier; ``same``: on the design
    tier). ``detection`` calibrates the design model's detectors on healthy design-tier runs and scores them under
    both protocols on healthy runs and on faults that begin in :data:`DETECTION_ONSET` (``detection.json``, a
    section of ``table2.md``), also in a finished reproduction. ``open_set`` scores the design model's unknown
    answer against every class of the fault zoo under both protocols (:func:`qbot_lab.study.open_set.open_set`;
    under the paper's, also commissioned on :data:`OPEN_SET_COMMISSION` lab-tier runs per known class), also in
    a finished reproduction. ``ladder`` adds the standard difficulty ladder
    (:data:`qbot_lab.study.sweep.LADDER`) with the fixed
    model, also to a finished reproduction. ``lab_rollouts``: train the lab-rollout model (``model_lab``; None: as
    ``scale.lab_rollouts``); without it none is trained, one trained earlier in ``out`` is kept and reported, and
    a later call with it trains it and scores everything again. ``datasets_from``: another reproduction's folder
    whose training and held-out datasets, where they are the same, are linked instead of simulated again (a
    paired comparison of trainings on one seed's data). ``members``: robots in the platoon (3-10; the paper's
    3), each fault drawn at any follower or link (:func:`~qbot_lab.sim.config.with_members`). ``executor``:
    ``process`` (process pools of ``workers`` here, the two models trained side by side) or ``dask`` (every
    simulation a task of the cluster at ``scheduler``, or of a local one of ``workers`` workers; the models
    trained in turn; the same tables). ``say`` gets one line per step;
    ``progress(stage, done, total)`` follows the dataset stages."""
    from qbot_lab.data.dataset import DatasetSpec
    from qbot_lab.diagnosis.baselines import feature_count

    if isinstance(scale, str):
        scale = _named(scale)
    if protocol not in PROTOCOLS:
        raise ReproductionError(f"unknown protocol {protocol!r}; known: {', '.join(PROTOCOLS)}")
    out, say = Path(out), say or (lambda text: None)
    settings = replace(scale.training, seed=seed)
    lab_rollouts = scale.lab_rollouts if lab_rollouts is None else lab_rollouts
    if isinstance(members, bool) or not isinstance(members, int) or not 3 <= members <= MAX_ROBOTS:
        raise ReproductionError(f"reproduce needs 3 to {MAX_ROBOTS} members (the paper's operator reads qbot3), "
                                f"got {members!r}")
    config = with_members(ExperimentConfig(), members)
    lab = lab_tier(config)
    seeds = {"train": seed, "test": seed + 1, "lab": seed + 2, "switching": seed, "training": seed,
             "detection": seed + 3}
    # D0 keeps one run per class more than the baselines have features (QD's covariances): 106 at 10 members
    train_per_class = max(scale.train_per_class, feature_count(members) + 1)
    specs = {"train": DatasetSpec(config, per_class=train_per_class, seed=seeds["train"]),
             "test": DatasetSpec(config, per_class=scale.test_per_class, seed=seeds["test"]),
             "lab": DatasetSpec(lab, per_class=scale.test_per_class, seed=seeds["lab"])}
    chosen = {key: value for key, value in asdict(scale).items() if key != "lab_rollouts"}  # it may be added later
    asked = {"scale": {**chosen, "training": asdict(settings)}, "seed": seed, "protocol": protocol,
             "experiment": to_mapping(config), "lab": to_mapping(lab)}
    from qbot_lab.data.executors import make_executor

    # with dask, one cluster runs every stage's simulations; it is reached before the folder is touched
    cluster = make_executor(executor, workers, scheduler) if executor == "dask" else None
    if cluster is None:
        make_executor(executor, workers, scheduler)  # an unknown engine, a scheduler without dask: refused here

    def simulations():
        return cluster if cluster is not None else make_executor("process", workers)

    with cluster if cluster is not None else nullcontext():
        stages = _Stages(out, json.loads(json.dumps(asked)))
        data = {name: out / "data" / name for name in specs}

        def dataset(name: str) -> Callable[[], None]:
            def work() -> None:
                from qbot_lab.data.dataset import generate

                generate(data[name], specs[name], simulations(),
                         progress=(lambda done, total: progress(f"{name} data", done, total)) if progress else None,
                         reuse=Path(datasets_from) / "data" / name if datasets_from else None)
            return work

        def runs(name: str) -> list:
            from qbot_lab.data.dataset import Dataset

            return list(Dataset(data[name]))

        # model folder: its DAgger rollouts' tier (model: the training's own, the quick preset's randomised tier);
        # model_lab has model's D0 and settings but the rollouts, so it starts from model's D0 stage
        tiers = {"model": settings.rollout_tier, "model_lab": "lab"}
        if "model_lab" not in stages.done:
            if not lab_rollouts:
                del tiers["model_lab"]
            else:  # added to a reproduction made without it: scored again, with it
                for later in ("evaluation", "report"):
                    stages.done.pop(later, None)

        def model(folder: str) -> Callable[[], None]:
            def work() -> None:
                from qbot_lab.diagnosis.training.dagger import start_from, train

                if folder != "model":
                    start_from(out / "model", out / folder)
                train(runs("train"), config, out / folder, replace(settings, rollout_tier=tiers[folder]),
                      progress=lambda text: say(f"  {text}"), executor=cluster)
            return work

        def models_side_by_side(finished: Callable[[str], None]) -> None:  # each fills the cores the other leaves idle
            from qbot_lab.diagnosis.training.side_by_side import TrainingJob, train_side_by_side

            jobs = [TrainingJob(folder, data["train"], config, out / folder, replace(settings, rollout_tier=tier),
                                None if folder == "model" else out / "model") for folder, tier in tiers.items()]
            train_side_by_side(*jobs, workers, say, finished)

        def evaluation() -> None:
            from qbot_lab.diagnosis.baselines import fit_baselines

            train_runs = runs("train")
            start = time.perf_counter()
            baselines = fit_baselines(train_runs, seed)  # fitted once on D0, scored under both protocols
            fit_s = time.perf_counter() - start
            result = {name: _evaluate(out, train_runs, runs(folder), baselines, fit_s, "model_lab" in tiers)
                      for name, folder in PROTOCOLS.items()}
            write_bytes(out / "evaluation.json", json.dumps({"protocols": result}).encode())

        def switching() -> None:
            from qbot_lab.study.switching import switching_experiment

            switching_experiment(out / "model", seeds["switching"], out / "switching", segment=scale.switching_segment)

        def difficulty_ladder() -> None:
            from qbot_lab.study.sweep import ladder as run_ladder

            result = run_ladder(out / "ladder", out / "model", runs("train"), seed,
                                simulations, per_class=scale.ladder_per_class,
                                say=lambda text: say(f"  {text}"), progress=progress)
            write_bytes(out / "ladder" / "ladder.json", json.dumps(result).encode())

        def detection_stage() -> None:
            from qbot_lab.data.dataset import Dataset, generate
            from qbot_lab.diagnosis.detection import calibrate_methods, healthy_runs, score_detection
            from qbot_lab.diagnosis.models import load_model, write_detection

            from qbot_lab.diagnosis.baselines import fit_baselines, score_baselines

            model = load_model(out / "model")
            calibration = healthy_runs(config, max(10, scale.test_per_class * 5 // 2), seed, threads=workers)
            detectors = calibrate_methods(model.classifiers, calibration)
            write_detection(out / "model", detectors, {"tier": "design", "runs": len(calibration), "seed": seed})
            # the baselines learn "none" as a fourth class from as many healthy training-tier runs as D0 has of a class
            healthy_d0 = out / "data" / "healthy_train"
            generate(healthy_d0, DatasetSpec(config, classes=("none",), per_class=train_per_class,
                                             seed=seeds["detection"] + 2), simulations())
            fitted = fit_baselines([*runs("train"), *Dataset(healthy_d0)], seed)
            result, adapted, baselines = {}, {}, {}
            for name, tier in (("paper", lab), ("same", config)):
                held_out = []
                for kind, spec in (("healthy", DatasetSpec(tier, classes=("none",), seed=seeds["detection"],
                                                           per_class=DETECTION_HEALTHY * scale.test_per_class)),
                                   ("onset", DatasetSpec(tier.replace(fault={"onset": list(DETECTION_ONSET)}),
                                                         per_class=scale.test_per_class, seed=seeds["detection"] + 1))):
                    folder = out / "data" / f"{kind}_{PROTOCOLS[name]}"
                    generate(folder, spec, simulations())
                    held_out += list(Dataset(folder))
                # the scoring tier's own runs, their labels never read, as many as the calibration's: the faults
                # of D0's classes from t = 0, as DAgger's rollouts (a lab records its platoon, faults or not)
                own = out / "data" / f"unlabelled_{PROTOCOLS[name]}"
                generate(own, DatasetSpec(tier, per_class=-(-len(calibration) // len(model.classes_)),
                                          seed=seeds["detection"] + 3), simulations())
                sets = {name: detectors, "adapted": calibrate_methods(model.classifiers, list(Dataset(own)),
                                                                      unlabelled=True)}
                scored = score_detection(model.classifiers, sets, held_out)
                result[name], adapted[name] = scored[name], scored["adapted"]
                baselines[name] = score_baselines(fitted, held_out, ["none", *model.classes_])["methods"]
            write_bytes(out / "detection.json", json.dumps({"protocols": result, "adapted": adapted,
                                                            "baselines": baselines}).encode())

        def open_set_stage() -> None:
            from qbot_lab.diagnosis.baselines import fit_baselines
            from qbot_lab.study import open_set as study

            per_class, fewest = scale.test_per_class, study.smallest_calibration(OPEN_SET_ALPHA)
            # the calibration and commissioning sizes follow the held-out sets' (quick: 100 and 50 runs per class)
            calibration = max(fewest, OPEN_SET_CALIBRATION * per_class // 40)
            commission = max(fewest, OPEN_SET_COMMISSION * per_class // 40)
            baselines = fit_baselines(runs("train"), seed)  # fitted once for both protocols
            for name, tier, commissioned in (("same", 0.0, 0), ("paper", 1.0, commission)):
                told = (lambda stage, done, total, name=name: progress(f"open set {name}: {stage}", done, total)) \
                    if progress else None
                study.open_set(out / "model", out / "open_set" / name, zoo=study.ZOO, per_class=per_class,
                               calibration_per_class=calibration, alpha=OPEN_SET_ALPHA, seed=seed,
                               workers=workers, tier=tier, commission_per_class=commissioned, baselines=baselines,
                               progress=told)

        def report() -> None:
            _report(out, seeds, asked, stages.done)

        models: list = [(folder, model(folder)) for folder in tiers]
        # both at once (each end recorded), with local processes
        if cluster is None and workers >= 2 and len(tiers) == 2 and not tiers.keys() & stages.done.keys():
            models = [(tuple(tiers), models_side_by_side)]
        work = [("train_data", dataset("train")), ("test_data", dataset("test")), ("lab_data", dataset("lab")),
                *models, ("evaluation", evaluation), ("switching", switching)]
        for wanted, name, stage in ((ladder, "ladder", difficulty_ladder), (detection, "detection", detection_stage),
                                    (open_set, "open_set", open_set_stage)):
            if wanted:
                work.append((name, stage))
                if name not in stages.done:
                    stages.done.pop("report", None)  # the report is written again, with it
        for name, stage in [*work, ("report", report)]:
            if isinstance(name, tuple):
                stages.run_together(name, stage, say)
            else:
                stages.run(name, stage, say)
        return json.loads((out / "results.json").read_text(encoding="utf-8"))


def _evaluate(out: Path, train_runs: list, test_runs: list, baselines: dict, fit_s: float,
              lab_rollouts: bool) -> dict[str, Any]:
    """Every method on one protocol's held-out runs: the model's four, the eight ``baselines`` fitted on D0 (in
    ``fit_s`` s), and with ``lab_rollouts`` the lab-rollout model's novices (``dagger_lab``)."""
    from qbot_lab.diagnosis.baselines import score_baselines
    from qbot_lab.diagnosis.models import evaluate_model

    shared = {r.meta["seed"] for r in train_runs} & {r.meta["seed"] for r in test_runs}
    if shared:
        raise ReproductionError(f"{len(shared)} held-out run seed(s) are also training seeds")
    ours = evaluate_model(out / "model", test_runs)
    start = time.perf_counter()
    base = score_baselines(baselines, test_runs, ours["classes"])
    classify_s = time.perf_counter() - start
    result = {"classes": ours["classes"], "methods": {**ours["methods"], **base["methods"]},
              "truth": [r.label for r in test_runs], "locations": [r.meta["fault"]["location"] for r in test_runs],
              "run_scores": ours["run_scores"], "baseline_predicted": base["predicted"],
              "classify_s": {**ours["classify_s"], "baselines": classify_s}, "baseline_fit_s": fit_s}
    if lab_rollouts:
        methods = evaluate_model(out / "model_lab", test_runs)["methods"]
        result["dagger_lab"] = {key: methods[key] for key in ("novice_d0", "dagger")}
    return result


def _summary(methods: dict[str, Any]) -> dict[str, Any]:
    keys = ("per_class", "accuracy", "correct", "total", "confusion", "positions")
    return {key: {k: m[k] for k in keys if k in m} for key, m in methods.items()}


def _report(out: Path, seeds: dict[str, int], asked: dict[str, Any],
            done: dict[str, float]) -> None:
    """results.json, table2.md and every figure, from the stages' files."""
    from qbot_lab.data.dataset import Dataset
    from qbot_lab.diagnosis.models import current_keys
    from qbot_lab.diagnosis.novice.causal import Novice
    from qbot_lab.study.figures import (
        plot_confusions,
        plot_estimates,
        plot_mean_norms,
        plot_per_class,
        plot_positions,
        plot_transfer,
    )
    from qbot_lab.diagnosis.detection import format_detection, plot_roc
    from qbot_lab.study.open_set import format_open_set
    from qbot_lab.study.switching import plot_switching
    from qbot_lab.study.table2 import (format_dagger_lab, format_positions, format_table2, markdown_four_class,
                                       markdown_table2)

    protocols = json.loads((out / "evaluation.json").read_text(encoding="utf-8"))["protocols"]
    for p in protocols.values():  # a folder of an earlier version keys the DAgger novice otherwise
        for key in ("methods", "run_scores", "classify_s", "dagger_lab"):
            if key in p:
                p[key] = current_keys(p[key])
    protocol = asked["protocol"]
    evaluation = protocols[protocol]
    switching = json.loads((out / "switching" / "switching.json").read_text(encoding="utf-8"))
    log = json.loads((out / "model" / "log.json").read_text(encoding="utf-8"))
    lab_rollouts = "dagger_lab" in evaluation  # the lab-rollout model was trained and scored
    figures = out / "figures"
    figures.mkdir(exist_ok=True)
    methods, classes = evaluation["methods"], evaluation["classes"]

    test = Dataset(out / "data" / PROTOCOLS[protocol])
    examples = [test.run(test.labels.index(c)) for c in classes]
    for name, checkpoint, title in (("fig8_estimates_d0.png", "novice_d0", "online estimates before DAgger (D0)"),
                                    ("fig9_estimates_dagger.png", "dagger", "online estimates after DAgger")):
        novice = Novice.load(out / "model", checkpoint)
        plot_estimates(novice, examples, figures / name, title)
    plot_switching(switching, figures / "fig10_switching.png")
    plot_mean_norms(classes, evaluation["truth"], evaluation["run_scores"], figures / "fig11_mean_norms.png")
    plot_per_class(methods, figures / "fig12_per_class.png")
    plot_confusions(methods, figures / "confusions.png")
    if any("positions" in m for m in methods.values()):  # (none in folders of earlier versions)
        plot_positions(methods, figures / "positions.png")
    plot_transfer({name: p["methods"] for name, p in protocols.items()}, figures / "transfer.png")
    shutil.copyfile(out / "model" / "dagger.png", figures / "dagger.png")
    if lab_rollouts:
        shutil.copyfile(out / "model_lab" / "dagger.png", figures / "dagger_lab_rollouts.png")
    saved = out / "detection.json"
    saved = json.loads(saved.read_text(encoding="utf-8")) if saved.exists() else {}
    detection = saved.get("protocols")
    four_class, adapted = saved.get("baselines", {}), saved.get("adapted", {})  # (none in earlier folders)
    if detection is not None:
        plot_roc(detection[protocol], figures / "detection_roc.png")
    opened = {name: json.loads((out / "open_set" / name / "open_set.json").read_text(encoding="utf-8"))
              for name in protocols if (out / "open_set" / name / "open_set.json").exists()}
    for name in opened:
        shutil.copyfile(out / "open_set" / name / "open_set.png", figures / f"open_set_{name}.png")
    ladder = out / "ladder" / "ladder.json"
    if ladder.exists():
        ladder = json.loads(ladder.read_text(encoding="utf-8"))
        for axis in ladder["axes"]:
            shutil.copyfile(out / "ladder" / axis / "sweep.png", figures / f"ladder_{axis}.png")
    else:
        ladder = None

    title = f"{asked['scale']['name']} scale, seed {asked['seed']}"
    sections = [f"# Table 2, reproduced ({title})"]
    for name in sorted(protocols, key=lambda n: n != protocol):
        sections += [f"## Protocol `{name}`: {_DESCRIBE[name]}", markdown_table2(protocols[name]["methods"])]
        if lab_rollouts:
            sections.append(format_dagger_lab(protocols[name]["dagger_lab"], markdown=True))
        positions = format_positions(protocols[name]["methods"], markdown=True)
        if positions:
            sections += ["### Per position: class named / located at the member / runs", positions]
        if detection is not None:
            sections += [f"### Detection: healthy runs and faults that begin in {DETECTION_ONSET[0]:g}-"
                         f"{DETECTION_ONSET[1]:g} s (detectors calibrated on healthy design-tier runs)",
                         format_detection(detection[name], markdown=True),
                         "Four classes (healthy + the paper's three, the same runs): the detecting methods answer "
                         "`none` until their first alarm; the baselines learnt `none` from healthy training-tier "
                         "runs beside D0 (as many as D0 has of a class)",
                         markdown_four_class({**{m: b["four_class"] for m, b in detection[name].items()},
                                              **four_class.get(name, {})})]
            if name in adapted:
                sections += ["#### The same runs, the detectors adapted to the scoring tier on unlabelled runs of it "
                             "(in each run every robot but the one furthest above its usual level counted healthy)",
                             format_detection(adapted[name], markdown=True)]
        if name in opened:
            sections += ["### Faults nobody trained for: the unknown answer against the fault zoo",
                         format_open_set(opened[name], markdown=True)]
    write_bytes(out / "table2.md", ("\n\n".join(sections) + "\n").encode())

    def dagger_log(entries: list) -> list:
        return [{k: e[k] for k in ("epoch", "samples_aggregated", "disagreement_rate", "validation")}
                for e in entries]

    entries = {name: {"methods": _summary(p["methods"]), "held_out": PROTOCOLS[name],
                      "table2": format_table2(p["methods"])} for name, p in protocols.items()}
    if lab_rollouts:
        for name, p in protocols.items():
            entries[name] |= {"dagger_lab": _summary(p["dagger_lab"]),
                              "dagger_lab_table": format_dagger_lab(p["dagger_lab"])}
    results = {
        "schema_version": 1, "kind": "qbot_lab.reproduction", "protocol": protocol, "classes": classes,
        "methods": entries[protocol]["methods"],
        "switching": switching["segments"],
        "dagger": dagger_log(log["epochs"]),
        "configuration": asked, "seeds": seeds,
        "timings": {"stages_s": dict(done), "classify_s": evaluation["classify_s"],
                    "baseline_fit_s": evaluation["baseline_fit_s"]},
        "versions": _versions(),
        "table2": entries[protocol]["table2"],
        "protocols": entries,
    }
    if lab_rollouts:
        log_lab = json.loads((out / "model_lab" / "log.json").read_text(encoding="utf-8"))
        results["dagger_lab_rollouts"] = dagger_log(log_lab["epochs"])
    if ladder is not None:
        results["ladder"] = ladder
    for name, block in opened.items():
        results["protocols"][name]["open_set"] = block
    if detection is not None:  # the ROC curves stay in detection.json; their areas come along
        for key, blocks in (("detection", detection), ("detection_adapted", adapted)):
            for name, block in blocks.items():
                results["protocols"][name][key] = {
                    method: {**b, "roc": {c: None if r is None else {"auc": r["auc"]} for c, r in b["roc"].items()}}
                    for method, b in block.items()}
        for name in detection:
            if name in four_class:
                results["protocols"][name]["baselines_four_class"] = _summary(four_class[name])
    write_bytes(out / "results.json", json.dumps(results, indent=1).encode())


_DESCRIBE = {"paper": "trained on the design tier, scored on 40 lab-tier runs per class (as the paper did)",
             "same": "trained and scored on the design tier"}
