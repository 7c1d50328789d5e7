"""A trained model folder (``qbot-lab train``): its format, its experts and novices loaded safely, and scoring.

A model folder holds ``expert.json`` (both experts' taps, the D0 experiment's configuration and platform),
``detection.json`` where a detector has been calibrated for it (``qbot-lab detect``), ``unknown.json`` where
the novices' online unknown answer has been too (``qbot-lab detect --unknown``), ``novice_d0.{pt,json}``,
``round-NNN.{pt,json}`` per DAgger epoch, ``dagger.{pt,json}`` (the final DAgger novice; ``novice.{pt,json}`` in
folders of earlier versions), ``aggregate-NNN.json`` (which rollout samples each epoch added), ``log.json`` and
``dagger.png``. Checkpoints are ``state_dict`` plus JSON, loaded with ``weights_only=True``."""

from __future__ import annotations

import copy
import functools
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from qbot_lab.data.platforms import config_from_mapping
from qbot_lab.diagnosis.detection import DETECTOR_SETS
from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert
from qbot_lab.diagnosis.novice.causal import CheckpointError, Novice
from qbot_lab.diagnosis.open_set import read_rejectors
from qbot_lab.diagnosis.pattern import label_of
from qbot_lab.diagnosis.scoring import score, score_positions
from qbot_lab.errors import QbotLabError
from qbot_lab.folders import read_json, read_kind
from qbot_lab.runs import UNLABELLED, Run, fault_member, write_bytes

__all__ = ["Model", "load_model", "check_compatible", "current_keys", "evaluate_model", "experiment_config",
           "read_expert_file", "write_expert_file", "TrainingLog"]

#: Table 2 method keys and where each comes from in a model folder.
METHODS = ("transmissibility", "transmissibility_extended", "novice_d0", "dagger")

#: Method keys of results written before the DAgger novice had one name (``dagger``), read as today's.
LEGACY_METHODS = {"transmissibility_dagger": "dagger"}


def current_keys(methods: dict[str, Any]) -> dict[str, Any]:
    """``methods`` (a mapping keyed by method) with any older key read as today's, order kept."""
    return {LEGACY_METHODS.get(key, key): value for key, value in methods.items()}


def write_expert_file(folder: Path, extended: TransmissibilityExpert, paper: TransmissibilityExpert,
                      experiment: dict[str, Any], platform: str) -> None:
    """Write ``expert.json``: both experts, the configuration (as a mapping) and platform of the model's D0."""
    write_bytes(Path(folder) / "expert.json", json.dumps({"extended": extended.to_json(), "paper": paper.to_json(),
                                                          "experiment": experiment, "platform": platform}).encode())


class TrainingLog:
    """The per-epoch training log ``log.json``, rewritten atomically after every epoch: its ``entries`` and the
    ``header`` written beside them (the settings, classes and the experts' orders)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        saved = read_json(self.path) if self.path.exists() else {"epochs": []}
        if not isinstance(saved, dict) or not isinstance(saved.get("epochs"), list):
            raise QbotLabError(f"{self.path} is not a training log (no epochs); choose another --out")
        self.entries: list[dict[str, Any]] = saved.pop("epochs")
        self.header: dict[str, Any] = saved

    def add(self, entry: dict[str, Any], header: dict[str, Any]) -> None:
        """Record epoch ``entry["epoch"]`` (dropping any later ones of an earlier, interrupted attempt)."""
        self.entries = [e for e in self.entries if e["epoch"] < entry["epoch"]] + [entry]
        write_bytes(self.path, json.dumps({**header, "epochs": self.entries}, indent=1).encode())


def read_expert_file(folder: Path) -> dict[str, Any]:
    """``expert.json`` of a model folder: both experts' taps and the experiment configuration of its D0."""
    path = Path(folder) / "expert.json"
    if not path.is_file():
        raise CheckpointError(f"{folder} is not a trained model folder (no expert.json)")
    try:
        saved = json.loads(path.read_text(encoding="utf-8"))
        for key in ("paper", "extended", "experiment"):
            saved[key]
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
        raise CheckpointError(f"{path} is not the expert file of a trained model (corrupt, or lacks {exc})") from None
    return saved


def experiment_config(folder: Path) -> Any:
    """The experiment configuration a model was trained under (its D0's; a testbed's or a CAV platoon's)."""
    saved = read_expert_file(folder)
    return config_from_mapping(saved["experiment"], saved.get("platform", "qbot"))


class Model(Mapping):
    """A trained model: its two offline experts and two online novices, keyed as in Table 2 (:data:`METHODS`),
    the experiment configuration its D0 came from (``config``) and the folder it was read from (``folder``; None
    for a model trained in a temporary folder). A training also leaves its log in ``log``.

    Examples
    --------
    >>> model = load_model("reproduction/model")          # doctest: +SKIP
    >>> model.predict(runs)                                # per run, the DAgger novice's class
    >>> model.decisions(run, "transmissibility_extended")  # per sample, the offline expert's
    >>> stream = model.stream()                            # live: stream.step(v, yaw_rate, seq=seq) per sample
    >>> lab = model.using("adapted")                       # the same, alarms from the thresholds adapted to a lab
    """

    def __init__(self, classifiers: dict[str, Any], config: Any, folder: Path | None = None,
                 detectors: dict[str, Any] | None = None, commissioned: dict[str, Any] | None = None,
                 rejectors: dict[str, Any] | None = None, evidence: int = 0, adapted: dict[str, Any] | None = None):
        self.classifiers, self.config, self.folder = dict(classifiers), config, folder
        #: detectors calibrated on healthy training-tier runs, on healthy runs of the robots (commissioned), and on
        #: unlabelled runs of the robots (adapted; :func:`qbot_lab.diagnosis.detection.calibrate_unlabelled`)
        self.detectors, self.commissioned = dict(detectors or {}), dict(commissioned or {})
        self.adapted = dict(adapted or {})
        #: the novices' online unknown answers (``qbot-lab detect --unknown``) and the samples they judge
        self.rejectors, self.evidence = dict(rejectors or {}), int(evidence)
        self.log: dict[str, Any] | None = None

    def __getitem__(self, method: str):
        return self.classifiers[LEGACY_METHODS.get(method, method)]

    def __iter__(self):
        return iter(self.classifiers)

    def __len__(self) -> int:
        return len(self.classifiers)

    def __repr__(self) -> str:
        return f"Model(classes={self.classes_}, folder={self.folder})"

    @property
    def classes_(self) -> list[str]:
        """The fault classes the model decides between, in its order."""
        return list(self["dagger"].classes_)

    def using(self, detectors: str) -> Model:
        """This model with the detector set ``detectors`` (one of :data:`DETECTOR_SETS`) in place of the training
        tier's, for everything that raises alarms (:meth:`stream`, :meth:`diagnose`, :meth:`classify`, the closed
        loop's drivers); the model itself is left as it is, and the online unknown answer stays the one
        ``detect --unknown`` calibrated on the training tier's alarms. A lab's set the model lacks is refused; the
        training tier's may be empty (no alarms: runs are decided as a model without ``qbot-lab detect`` decides)."""
        if detectors not in DETECTOR_SETS:
            raise CheckpointError(f"unknown detector set {detectors!r}; known: {', '.join(DETECTOR_SETS)}")
        found = {"training": self.detectors, "commissioned": self.commissioned, "adapted": self.adapted}[detectors]
        if not found and detectors != "training":
            option = {"commissioned": "--commission", "adapted": "--adapt"}[detectors]
            raise CheckpointError(f"the model has no {detectors} detectors: calibrate them with qbot-lab detect "
                                  f"{option} DATA")
        chosen = copy.copy(self)
        chosen.detectors = dict(found)
        return chosen

    def _method(self, method: str):
        if LEGACY_METHODS.get(method, method) not in self.classifiers:
            raise CheckpointError(f"no method {method!r} in the model; known: {', '.join(self.classifiers)}")
        return self[method]

    def predict(self, runs: Run | Sequence[Run], method: str = "dagger") -> list[str]:
        """Per run, the class ``method`` decides from the run's measurements alone (its label is never read)."""
        return self._method(method).predict([runs] if isinstance(runs, Run) else list(runs))

    def decisions(self, run: Run, method: str = "dagger") -> list[str | None]:
        """Per sample, the class ``method`` decides at that sample (the novices from the past alone; None where an
        expert's noncausal window is undefined)."""
        classes = self._method(method).classes_
        return [classes[i] if i >= 0 else None for i in self._method(method).decisions(run)]

    def stream(self, runs: int = 1, method: str = "dagger"):
        """An online classifier of ``method`` (a novice) for live samples: ``step(v, yaw_rate)`` per sample, each
        of shape (robots,), or (runs, robots) with ``runs`` > 1, returns the decision so far
        (:class:`~qbot_lab.diagnosis.novice.online.OnlineClassifier`), with the model's calibrated detector where
        it has one (``decision.detected``) and its unknown answer where it has one (``decision.unknown``)."""
        return self.streamer(method)(runs=runs)

    def streamer(self, method: str = "dagger") -> functools.partial:
        """What :meth:`stream` makes its online classifiers with, ``runs`` left to give: the novice, the platoon's
        size, its detector and unknown answer (a closed-loop driver's ``online``; it carries no other classifier)."""
        from qbot_lab.diagnosis.novice.online import OnlineClassifier

        novice = self._method(method)
        if not isinstance(novice, Novice):
            raise CheckpointError(f"{method} is an offline expert: only the novices classify online")
        platoon = self.config.platoon  # the testbed's robots, or the CAV platoon's vehicles
        robots = platoon.robots if hasattr(platoon, "robots") else len(platoon.models)
        rejector = self.rejectors.get(method)
        return functools.partial(OnlineClassifier, novice, robots=robots, detector=self.detectors.get(method),
                                 rejector=rejector, evidence=self.evidence if rejector is not None else 0)

    def evaluate(self, runs: Sequence[Run]) -> dict[str, Any]:
        """Every classifier on labelled ``runs``, as :func:`evaluate_model`."""
        return evaluate_model(self, runs)

    def diagnose(self, run: Run, method: str = "dagger") -> dict[str, Any]:
        """Healthy or faulty, and since when: the time of ``method``'s first alarm (s, None: healthy throughout),
        and then its class and the member it is located at (the run's class, located where most samples after
        the alarm place it); needs a calibrated detector (``qbot-lab detect``)."""
        from qbot_lab.diagnosis.detection import diagnose

        if method not in self.detectors:
            raise CheckpointError(f"no calibrated detector for {method!r} in the model: run qbot-lab detect first")
        verdict = diagnose(self._method(method), self.detectors[method], run)
        return {key: verdict[key] for key in ("alarm_s", "class", "member")}


    def classify(self, run: Run, method: str = "dagger") -> dict[str, Any]:
        """One run's answer, for runs nobody labelled: with a calibrated detector, :meth:`diagnose`'s (healthy
        until the alarm); without, the class ``method`` decides for the run, located where most of its samples
        place it (``alarm_s`` None)."""
        if method in self.detectors:
            return self.diagnose(run, method)
        from qbot_lab.diagnosis.detection import located_member, site_decisions

        classifier = self._method(method)
        return {"alarm_s": None, "class": label_of(classifier, classifier.evidence(run)),
                "member": located_member(site_decisions(classifier, run)[1])}


def check_compatible(model: Model, config: Any, what: Any) -> None:
    """Raise unless runs of experiment configuration ``config`` (``what`` names them) suit ``model``: the same
    platform, platoon size and sample time as its D0."""
    mine, theirs = model.config, config
    if type(mine) is not type(theirs):
        raise CheckpointError(f"{what} holds runs of another platform than the model's")
    if hasattr(mine, "sim") and mine.sim.sample_time != theirs.sim.sample_time:
        raise CheckpointError(f"{what} is sampled every {theirs.sim.sample_time:g} s, the model every "
                              f"{mine.sim.sample_time:g} s: import the recordings with sample_time = "
                              f"{mine.sim.sample_time:g}")
    if hasattr(mine, "platoon") and hasattr(mine.platoon, "robots") and mine.platoon.robots != theirs.platoon.robots:
        raise CheckpointError(f"{what} holds platoons of {theirs.platoon.robots} robots, the model's of "
                              f"{mine.platoon.robots}")


def load_model(folder: Path) -> Model:
    """The model in a folder written by ``qbot-lab train`` (or :func:`qbot_lab.train`), checkpoints read with
    ``weights_only=True``."""
    folder = Path(folder)
    saved = read_expert_file(folder)
    classifiers = {
        "transmissibility": TransmissibilityExpert.from_json(saved["paper"]),
        "transmissibility_extended": TransmissibilityExpert.from_json(saved["extended"]),
        "novice_d0": Novice.load(folder, "novice_d0"),
        "dagger": Novice.load(folder, "dagger"),
    }
    for key, decision in read_pattern_decisions(folder).items():
        classifiers[key].pattern_ = decision
    detectors, commissioned, adapted = read_detection(folder)
    rejectors, about = read_rejectors(folder)
    return Model(classifiers, config_from_mapping(saved["experiment"], saved.get("platform", "qbot")), folder,
                 detectors, commissioned, rejectors, int(about.get("evidence", 0)), adapted)


#: A model folder's decisions on the whole residual pattern (:mod:`qbot_lab.diagnosis.pattern`), per method.
PATTERN_FILE = "pattern.json"


def write_pattern_decisions(folder: Path, decisions: dict[str, Any]) -> None:
    """Write ``pattern.json`` into a model folder (its methods' pattern decisions), or remove it where there are
    none (every class explained: the lowest norm decides)."""
    path = Path(folder) / PATTERN_FILE
    if not decisions:
        path.unlink(missing_ok=True)
        return
    data = {"kind": "qbot_lab.pattern", "schema_version": 1,
            "methods": {key: decision.to_json() for key, decision in decisions.items()}}
    write_bytes(path, json.dumps(data, indent=1).encode())


def read_pattern_decisions(folder: Path) -> dict[str, Any]:
    """The pattern decisions of a model folder's ``pattern.json``, per method (empty where it has none)."""
    from qbot_lab.diagnosis.pattern import PatternDecision

    found = read_kind(Path(folder) / PATTERN_FILE, "qbot_lab.pattern",
                      lambda data: {k: PatternDecision.from_json(v) for k, v in data["methods"].items()},
                      "a pattern-decision file", CheckpointError)
    return found or {}


#: A model folder's calibrated detectors (``qbot-lab detect``).
DETECTION_FILE = "detection.json"


def write_detection(folder: Path, detectors: dict[str, Any], about: dict[str, Any],
                    commissioned: dict[str, Any] | None = None, adapted: dict[str, Any] | None = None) -> None:
    """Write ``detection.json``: the detectors per method calibrated on healthy training-tier runs (``about``
    says which), and, if any, those commissioned on a few healthy runs of the robots themselves and those adapted
    to them on unlabelled runs."""
    data = {"kind": "qbot_lab.detection", "schema_version": 1, "calibration": about,
            "methods": {k: d.to_json() for k, d in detectors.items()}}
    for key, found in (("commissioned", commissioned), ("adapted", adapted)):
        if found:
            data[key] = {k: d.to_json() for k, d in found.items()}
    write_bytes(Path(folder) / DETECTION_FILE, json.dumps(data, indent=1).encode())


def read_detection(folder: Path) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """The detectors of ``detection.json`` (empty where the model has none): calibrated, commissioned, adapted."""
    from qbot_lab.diagnosis.detection import Detector

    def sets(data: dict) -> tuple[dict[str, Any], ...]:
        return tuple({k: Detector.from_json(v) for k, v in found.items()}
                     for found in (data["methods"], data.get("commissioned", {}), data.get("adapted", {})))

    found = read_kind(Path(folder) / DETECTION_FILE, "qbot_lab.detection", sets, "a detector file", CheckpointError)
    return found if found is not None else ({}, {}, {})


def evaluate_model(model: Model | Path, runs: Sequence[Run]) -> dict[str, Any]:
    """Every classifier of a model (or model folder) on ``runs``: per-class k/n, accuracy and confusion
    (``methods``), each run's per-class mean residual norm, the basis of its decision (``run_scores``), and
    classify times (s)."""
    import time

    model = model if isinstance(model, Model) else load_model(model)
    classes = model.classes_
    truth = [run.label for run in runs]
    unknown = sorted(set(truth) - set(classes) - ({"none"} if model.detectors else set()))
    if UNLABELLED in unknown:
        raise CheckpointError(f"{truth.count(UNLABELLED)} of the runs are unlabelled: qbot-lab classify decides them "
                              "(evaluate needs labels)")
    if unknown:
        hint = " (healthy runs need a calibrated detector: qbot-lab detect)" if unknown == ["none"] else ""
        raise CheckpointError(f"the runs hold class(es) {', '.join(unknown)} the model was not trained on{hint}")
    extra = {}
    if model.detectors:
        from qbot_lab.diagnosis.detection import score_detection

        sets = {"detection": model.detectors, "detection_commissioned": model.commissioned,
                "detection_adapted": model.adapted}
        extra = score_detection(model.classifiers, {k: v for k, v in sets.items() if v}, runs)
        runs = [run for run in runs if run.label != "none"]  # the classification tables: the fault runs
        truth = [run.label for run in runs]
    methods, run_scores, timings = {}, {}, {}
    members = [fault_member(run.meta.get("fault", {})) for run in runs]
    for key in METHODS:
        start = time.perf_counter()
        found = [model[key].evidence(run) for run in runs]
        timings[key] = time.perf_counter() - start
        scores, located = [e.scores for e in found], [e.located for e in found]
        predicted = [label_of(model[key], e) for e in found]
        methods[key] = score(truth, predicted, classes)
        if any(m is not None for m in located):  # a method that locates the fault (not the paper's operator)
            methods[key]["positions"] = score_positions(truth, members, predicted, located, classes)
        run_scores[key] = [[float(x) for x in s] for s in scores]
    return {"classes": classes, "methods": methods, "run_scores": run_scores, "classify_s": timings, **extra}
