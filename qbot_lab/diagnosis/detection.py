"""Healthy or faulty, and since when: output-only fault detection with a calibrated false-alarm rate.

The statistic is the one the experts and novices already locate faults with: at each robot, its healthy
operator's residual norm relative to that norm's healthy level (a fault at the robot, or on its incoming link,
breaks the healthy relation there); at each sample, the largest over the robots. An alarm is raised once the
statistic has stayed above a threshold for ``hold`` samples, and the decision is ``healthy`` until then.

The threshold is calibrated on healthy runs of the training tier alone, to a false-alarm rate per hour of platoon
operation: the largest held statistic of a healthy run follows an extreme-value law, a Gumbel fitted to those
maxima (:func:`scipy.stats.gumbel_r.fit`) gives the level a run of ``T`` s exceeds with probability
``rate * T / 3600``, and that level is the threshold. A few hundred healthy runs cannot show a rate of one alarm in
ten hours by counting; the fitted tail extrapolates it, and the threshold is never below the largest maximum the
calibration runs showed (Basseville and Nikiforov, *Detection of Abrupt Changes*, 1993, Ch. 2 frames the trade-off of
false alarms against delay).

A lab can also adapt the threshold to its own robots without labels (:func:`calibrate_unlabelled`): a fault
enters one member (every fault class here does), so in any run of the platoon, faulty or not, every robot but the
one furthest above its usual level shows healthy residuals; their maxima over unlabelled runs calibrate each
robot's threshold, each robot given its share of the run's false-alarm chance.

The novices' statistic is causal (the window ``k - w .. k``); the offline expert's windows are noncausal, so its
statistic at sample k is that of the window ending at k, and the FIR's look-ahead (``d`` samples) comes on top.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run

__all__ = ["Detector", "statistic", "robot_statistics", "held", "calibrate", "calibrate_unlabelled", "first_alarm",
           "site_decisions", "since_alarm", "diagnose", "score_detection", "format_detection", "plot_roc",
           "healthy_runs", "calibration_runs", "calibrate_methods",
           "DETECTING", "DETECTOR_SETS", "DEFAULT_RATE", "DEFAULT_HOLD", "check_rate"]

#: The detector sets a model can carry (``qbot-lab detect``), as :meth:`qbot_lab.diagnosis.models.Model.using`
#: names them: calibrated on healthy training-tier runs, commissioned on healthy runs of the robots, adapted on
#: unlabelled runs of the robots.
DETECTOR_SETS = ("training", "commissioned", "adapted")

#: False alarms per hour of platoon operation the threshold is calibrated to, unless told otherwise.
DEFAULT_RATE = 0.1
#: Samples the statistic must stay above the threshold before an alarm (0.5 s at the paper's 10 Hz).
DEFAULT_HOLD = 5


def check_rate(rate: float) -> float:
    """Refuse a false-alarm rate that is not a number in (0, 1) per hour."""
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0.0 < rate < 1.0:
        raise QbotLabError(f"the false-alarm rate must lie in (0, 1) per hour, got {rate!r}")
    return float(rate)


def statistic(classifier: Any, run: Run, detector: Detector | None = None) -> np.ndarray:
    """Per sample, the largest healthy-operator norm over the robots relative to its healthy level, shape (N,);
    NaN where no full window ends (the novices' own causal windows; the expert's window ending at the sample).
    With a ``detector``, the statistic it watches (:meth:`Detector.watch`)."""
    robots = robot_statistics(classifier, run)
    return _largest(robots) if detector is None else detector.watch(robots)


def robot_statistics(classifier: Any, run: Run) -> np.ndarray:
    """Per detector robot and sample, its healthy-operator norm relative to its healthy level, shape (robots, N),
    for the window ending at the sample (NaN where none does)."""
    from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert

    if isinstance(classifier, TransmissibilityExpert):
        anomaly = classifier.anomaly(run)  # windows k .. k + w
        w = classifier.window
        ending = np.full(anomaly.shape, np.nan)
        ending[:, w:] = anomaly[:, :-w]
        return ending
    norms = classifier.group_norms(run, networks=[i for i, s in enumerate(classifier.specs) if s.label == "healthy"])
    ending = np.stack([norms[d] / level for d, level in zip(classifier.detectors, classifier.detector_levels_)])
    ending[:, : classifier.params.window] = np.nan
    return ending


def _largest(values: np.ndarray) -> np.ndarray:
    """Per column of ``values`` (rows, N), the largest defined value; NaN where none is."""
    largest = np.where(np.isnan(values), -np.inf, values).max(axis=0)
    return np.where(np.isneginf(largest), np.nan, largest)


def held(values: np.ndarray, hold: int) -> np.ndarray:
    """Per sample, the smallest of the last ``hold`` values (NaN counts as below any threshold): what has stayed
    above a level for ``hold`` samples."""
    filled = np.where(np.isnan(values), -np.inf, values)
    if hold <= 1:
        return filled
    windows = np.lib.stride_tricks.sliding_window_view(np.concatenate([np.full(hold - 1, -np.inf), filled]), hold)
    return windows.min(axis=1)


@dataclass(frozen=True)
class Detector:
    """A calibrated alarm: ``threshold`` on the statistic held for ``hold`` samples, set for ``rate`` false alarms
    per hour on ``runs`` healthy runs of ``run_s`` s each, the Gumbel ``location`` and ``scale`` fitted to their
    maxima, and the ``largest`` of those (the threshold is never below it). ``weights``, one per watched robot
    (None: 1 each), multiply the robots' statistics before the largest is taken (:meth:`watch`): with each the
    threshold over that robot's own, every robot alarms at its own threshold."""

    threshold: float
    hold: int
    rate: float
    runs: int
    run_s: float
    largest: float
    location: float
    scale: float
    weights: tuple[float, ...] | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Detector:
        try:
            found = {key: data[key] for key in cls.__dataclass_fields__ if key != "weights"}
            weights = data.get("weights")  # absent from a model saved before robots had thresholds of their own
            return cls(**found, weights=None if weights is None else tuple(float(w) for w in weights))
        except (KeyError, TypeError, ValueError) as exc:
            raise QbotLabError(f"not a saved detector: {exc}") from None

    def factors(self, robots: int) -> np.ndarray:
        """Each of ``robots`` watched robots' weight, shape (robots, 1) (1 each without weights); refused where the
        detector was calibrated on another number of robots."""
        if self.weights is None:
            return np.ones((robots, 1))
        if len(self.weights) != robots:
            raise QbotLabError(f"this detector watches {len(self.weights)} robots, the statistics are of {robots}")
        return np.asarray(self.weights, dtype=float)[:, None]

    def watch(self, robots: np.ndarray) -> np.ndarray:
        """The statistic this detector watches, from the per-robot statistics (robots, N)
        (:func:`robot_statistics`): per sample, the largest robot's, each multiplied by its weight."""
        return _largest(robots if self.weights is None else robots * self.factors(len(robots)))

    def alarm(self, values: np.ndarray) -> int | None:
        """The first sample at which the statistic ``values`` (N,) has stayed above the threshold for ``hold``
        samples, or None."""
        return first_alarm(values, self)


def first_alarm(values: np.ndarray, detector: Detector) -> int | None:
    """The first sample of ``values`` whose held value reaches ``detector.threshold``, or None."""
    above = np.flatnonzero(held(values, detector.hold) >= detector.threshold)
    return int(above[0]) if above.size else None


def calibrate(statistics: Sequence[np.ndarray], sample_time: float, rate: float = DEFAULT_RATE,
              hold: int = DEFAULT_HOLD) -> Detector:
    """The threshold for ``rate`` false alarms per hour from healthy runs' statistics (each (N,), sampled every
    ``sample_time`` s)."""
    rate, hold = check_rate(rate), _check_hold(hold)
    maxima = np.array([np.max(held(s, hold)) for s in statistics])
    run_s = float(np.median([len(s) for s in statistics])) * sample_time
    return _fitted(maxima, 1, rate, hold, run_s)


def calibrate_unlabelled(statistics: Sequence[np.ndarray], sample_time: float, rate: float = DEFAULT_RATE,
                         hold: int = DEFAULT_HOLD) -> Detector:
    """The threshold for ``rate`` false alarms per hour from unlabelled runs of the platoon, faulty or healthy
    (each run's per-robot statistics, (robots, N), :func:`robot_statistics`).

    A fault enters one member, so a robot is healthy in most runs, and its lower quartile of run means is a
    healthy level of its own. In each run the robot furthest above its level is set aside as the one a fault may
    enter; every other robot's held maximum is a healthy maximum of that robot. Each robot gets a threshold from
    its own maxima at 1/robots of a run's false-alarm chance (robots differ on another tier, and set aside by the
    raw largest, the higher robot of a healthy platoon would never be counted), and alarms at it: the detector's
    threshold is the highest, and its weights scale each robot's statistic to it."""
    rate, hold = check_rate(rate), _check_hold(hold)
    robots = {len(s) for s in statistics}
    if len(robots) != 1 or min(robots) < 2:
        raise QbotLabError(f"calibrating on unlabelled runs needs one platoon of at least 2 watched robots, got "
                           f"{sorted(robots)}")
    means = np.array([[np.nanmean(row) if np.isfinite(row).any() else np.nan for row in s] for s in statistics])
    level = np.nanpercentile(means, 25, axis=0)
    located = np.argmax(np.nan_to_num(means / level, nan=-np.inf), axis=1)
    run_s = float(np.median([values.shape[1] for values in statistics])) * sample_time
    counted = [int(np.sum(located != i)) for i in range(len(level))]
    if min(counted) < 10:
        raise QbotLabError(f"calibrating on unlabelled runs takes at least 10 runs in which each watched robot is "
                           f"counted healthy; of {len(statistics)} runs, watched robot {int(np.argmin(counted)) + 1} "
                           f"is counted in {min(counted)}: give more runs")
    per_robot = [_fitted(np.array([np.max(held(values[i], hold)) for values, a in zip(statistics, located)
                                   if a != i]), len(level), rate, hold, run_s) for i in range(len(level))]
    chosen = max(per_robot, key=lambda d: d.threshold)
    return replace(chosen, runs=len(statistics), largest=max(d.largest for d in per_robot),
                   weights=tuple(chosen.threshold / d.threshold for d in per_robot))


def _check_hold(hold: int) -> int:
    if isinstance(hold, bool) or not isinstance(hold, int) or hold < 1:
        raise QbotLabError(f"hold must be a whole number of samples, at least 1, got {hold!r}")
    return hold


def _fitted(maxima: np.ndarray, shares: int, rate: float, hold: int, run_s: float) -> Detector:
    """The detector whose threshold a healthy maximum of ``maxima`` exceeds with probability ``rate * run_s /
    3600 / shares`` (a Gumbel fitted to them), never below the largest of them."""
    from scipy.stats import gumbel_r

    maxima = maxima[np.isfinite(maxima)]
    if len(maxima) < 10:
        raise QbotLabError(f"calibrating a detector takes at least 10 healthy maxima with a full window, got "
                           f"{len(maxima)}")
    per_run = min(rate * run_s / 3600.0, 0.5) / shares  # the chance that a healthy run (robot) raises an alarm
    location, scale = gumbel_r.fit(maxima)
    threshold = float(max(gumbel_r.ppf(1.0 - per_run, location, scale), maxima.max()))
    return Detector(threshold, hold, rate, int(len(maxima)), run_s, float(maxima.max()), float(location),
                    float(scale))


def site_decisions(classifier: Any, run: Run) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the decided class (index into ``classes_``; -1 where none) and the robot it is located at, for
    the window ending at the sample (the expert's windows moved to end there)."""
    from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert

    classes, robots = classifier.site_decisions(run)
    if isinstance(classifier, TransmissibilityExpert):
        w = classifier.window
        classes = np.concatenate([np.full(w, -1), classes[:-w]])
        robots = np.concatenate([np.full(w, -1), robots[:-w]])
    return classes, robots


class _Evidence:
    """What a classifier computes of one run for detection, each at most once whatever the detectors asking:
    the per-robot statistics, the per-sample sites and the per-run class."""

    def __init__(self, classifier: Any, run: Run):
        self.classifier, self.run = classifier, run
        self.robots = robot_statistics(classifier, run)
        self._decided: dict[int, str] = {}

    @functools.cached_property
    def sites(self) -> tuple[np.ndarray, np.ndarray]:
        return site_decisions(self.classifier, self.run)

    def decided(self, alarm: int) -> str:
        """The class decided on the run from ``alarm`` on (:func:`since_alarm`), once per start sample."""
        from qbot_lab.diagnosis.pattern import label_of

        start = since_alarm(self.classifier, self.run, alarm)
        if start not in self._decided:
            self._decided[start] = label_of(self.classifier, self.classifier.evidence(self.run, since=start))
        return self._decided[start]

    def verdict(self, detector: Detector) -> dict[str, Any]:
        """:func:`diagnose`'s answer for ``detector``."""
        alarm = detector.alarm(detector.watch(self.robots))
        if alarm is None:
            return {"alarm": None, "alarm_s": None, "class": "healthy", "member": None}
        return {"alarm": alarm, "alarm_s": float(self.run.t[alarm]), "class": self.decided(alarm),
                "member": located_member(self.sites[1][alarm:])}


def since_alarm(classifier: Any, run: Run, alarm: int) -> int:
    """The sample a detected run is classified from (the windows that begin there or later): its alarm, so that
    the healthy stretch before a fault's onset does not enter the class (a delay that begins mid-run looks
    healthy, not delayed, before it); earlier only where fewer than two of the classifier's windows follow."""
    window = classifier.window if hasattr(classifier, "window") else classifier.params.window
    return max(0, min(alarm, run.samples - 2 * window))


def located_member(robots: np.ndarray) -> int | None:
    """The member most of the per-sample locations ``robots`` (1-based; 0 or -1: none) place a fault at."""
    located = robots[robots > 0]
    return int(np.bincount(located).argmax()) if located.size else None


def diagnose(classifier: Any, detector: Detector, run: Run) -> dict[str, Any]:
    """Healthy or faulty, and since when: the first alarm (its sample and time in s; None: healthy throughout),
    then the class (the classifier's per-run decision on the run from the alarm on, :func:`since_alarm`) and the
    member most samples after the alarm locate it at."""
    return _Evidence(classifier, run).verdict(detector)


def score_detection(classifiers: dict[str, Any], detector_sets: dict[str, dict[str, Detector]],
                    runs: Sequence[Run]) -> dict[str, dict[str, Any]]:
    """Per set of detectors (calibrated, commissioned, ...) and method: false alarms on the healthy runs (label
    ``none``), detections of the faulty ones (per class too: [detected, runs]), the delay from each fault's onset
    to its alarm and to the first sample after it deciding the right ``class@member`` (s), the detected runs whose
    diagnosis (:func:`diagnose`) names the right class and member, and the four-class table (``none`` where no
    alarm was raised, else the method's per-run class). Each run's statistic, sites and class are computed once
    for every set."""
    from qbot_lab.diagnosis.scoring import score
    from qbot_lab.runs import fault_member

    healthy = [run for run in runs if run.label == "none"]
    hours = sum(float(run.t[-1] - run.t[0]) for run in healthy) / 3600.0
    labels = [run.label for run in runs]
    evidence = {method: [_Evidence(classifiers[method], run) for run in runs]
                for method in dict.fromkeys(m for detectors in detector_sets.values() for m in detectors)}
    out: dict[str, dict[str, Any]] = {}
    for name, detectors in detector_sets.items():
        out[name] = {}
        for method, detector in detectors.items():
            classes = list(classifiers[method].classes_)
            false, predicted, delays, to_correct, peaks, diagnosed = 0, [], [], [], [], 0
            by_class = {c: [0, labels.count(c)] for c in classes if c in labels}
            for run, facts in zip(runs, evidence[method]):
                peaks.append(float(np.max(held(detector.watch(facts.robots), detector.hold))))
                verdict = facts.verdict(detector)
                alarm = verdict["alarm"]
                predicted.append("none" if alarm is None else verdict["class"])
                if run.label == "none" or alarm is None:
                    false += run.label == "none" and alarm is not None
                    continue
                dt = float(run.t[1] - run.t[0])
                onset, member = float(run.meta["fault"].get("onset", 0.0)), fault_member(run.meta["fault"])
                delays.append(alarm * dt - onset)
                by_class[run.label][0] += 1
                diagnosed += int(verdict["class"] == run.label and verdict["member"] == member)
                decided, located = facts.sites
                right = np.flatnonzero((np.arange(run.samples) >= alarm) & (decided == classes.index(run.label))
                                       & (located == member))
                if right.size:
                    to_correct.append(float(right[0] * dt - onset))
            out[name][method] = {
                "healthy_runs": len(healthy), "false_alarms": int(false),
                "false_alarms_per_hour": false / hours if hours else None,
                "fault_runs": len(runs) - len(healthy), "detected": len(delays), "detected_by_class": by_class,
                "delay_s": _spread(delays), "to_correct_s": _spread(to_correct),
                "correct_after_detection": diagnosed,
                "four_class": score(labels, predicted, ["none", *classes]),
                "threshold": detector.threshold,
                "roc": _roc(labels, peaks, classes),
            }
    return out


def format_detection(block: dict[str, Any], markdown: bool = False) -> str:
    """A :func:`score_detection` result as a table, one row per method: false alarms, detections, the delays from
    onset (s), the runs diagnosed right, the four-class accuracy and the worst class's AUROC."""
    from qbot_lab.diagnosis.scoring import format_table

    def spread(s):
        return "-" if s["median"] is None else f"{s['median']:.1f} / {s['p95']:.1f}"

    def auc(b):
        areas = [c["auc"] for c in b["roc"].values() if c is not None]
        return f"{min(areas):.3f}" if areas else "-"

    rows = [[method, f"{b['false_alarms']}/{b['healthy_runs']}",
             "-" if b["false_alarms_per_hour"] is None else f"{b['false_alarms_per_hour']:.2f}",
             f"{b['detected']}/{b['fault_runs']}", spread(b["delay_s"]),
             f"{b['correct_after_detection']}/{b['fault_runs']}", spread(b["to_correct_s"]),
             f"{100 * b['four_class']['accuracy']:.1f} %", auc(b)] for method, b in block.items()]
    return format_table(["method", "false alarms", "per hour", "detected", "delay s (median / p95)",
                         "class@member", "to it s (median / p95)", "four-class", "AUROC (worst class)"], rows,
                        rule=not markdown, markdown=markdown)


def _roc(labels: Sequence[str], peaks: Sequence[float], classes: Sequence[str]) -> dict[str, Any]:
    """Per fault class, the ROC of the runs' largest held statistic, healthy runs against that class's: the
    curve's false and true positive rates and its area (None where either side has no run)."""
    from sklearn.metrics import roc_auc_score, roc_curve

    labels, peaks = np.asarray(labels), np.nan_to_num(np.asarray(peaks), neginf=-1e9)
    out = {}
    for label in classes:
        keep = (labels == "none") | (labels == label)
        truth = labels[keep] == label
        if truth.all() or not truth.any():
            out[label] = None
            continue
        fpr, tpr, _ = roc_curve(truth, peaks[keep])
        out[label] = {"auc": float(roc_auc_score(truth, peaks[keep])), "fpr": fpr.tolist(), "tpr": tpr.tolist()}
    return out


def plot_roc(block: dict[str, Any], path) -> None:
    """The detection statistic's ROC per method (panels) and fault class (lines) of a :func:`score_detection`
    result, as a PNG."""
    from qbot_lab.figures import pyplot, save_png

    plt = pyplot()
    fig, axes = plt.subplots(1, len(block), figsize=(3.4 * len(block), 3.3), squeeze=False)
    for ax, (method, result) in zip(axes[0], block.items()):
        for label, curve in result["roc"].items():
            if curve is not None:
                ax.plot(curve["fpr"], curve["tpr"], lw=1.2, label=f"{label} (AUC {curve['auc']:.3f})")
        ax.plot([0, 1], [0, 1], color="0.7", lw=0.8, ls=":")
        ax.set(title=method, xlabel="healthy runs alarmed", xlim=(0, 1), ylim=(0, 1.02))
        ax.legend(fontsize=7, loc="lower right")
    axes[0, 0].set_ylabel("fault runs alarmed")
    fig.suptitle("detection statistic: healthy runs against each fault class", fontsize=9)
    fig.tight_layout()
    save_png(fig, path)


def _spread(values: Sequence[float]) -> dict[str, float | None]:
    """Median and 95th percentile (s), None for none."""
    if not values:
        return {"median": None, "p95": None}
    return {"median": float(np.median(values)), "p95": float(np.percentile(values, 95))}


#: The methods that carry healthy operators, and so a detection statistic (the paper's operator has none).
DETECTING = ("transmissibility_extended", "novice_d0", "dagger")
#: Dataset seed of the calibration runs, offset by the user's seed: their run seeds are nobody else's.
CALIBRATION_SEED = 7_000_003


def healthy_runs(config: Any, count: int, seed: int = 0, threads: int = 2) -> list[Run]:
    """``count`` healthy runs of ``config``'s tier and platform, with run seeds of their own."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 10:
        raise QbotLabError(f"calibrating takes at least 10 healthy runs, got {count!r}")
    return calibration_runs(config, "none", count, seed, threads)


def calibration_runs(config: Any, label: str, count: int, seed: int = 0, threads: int = 2) -> list[Run]:
    """``count`` runs of class ``label`` of ``config``'s tier and platform, with run seeds of their own."""
    from qbot_lab.data.dataset import run_seed
    from qbot_lab.data.platforms import platform_of, simulator

    seeds = [run_seed(CALIBRATION_SEED + seed, label, i) for i in range(count)]
    return simulator(platform_of(config), threads)(config.replace(fault={"name": label}), seeds)


def calibrate_methods(classifiers: dict[str, Any], runs: Sequence[Run], rate: float = DEFAULT_RATE,
                      hold: int = DEFAULT_HOLD, unlabelled: bool = False) -> dict[str, Detector]:
    """A detector per method of :data:`DETECTING` in ``classifiers``, calibrated on the healthy ``runs``; with
    ``unlabelled``, on runs whatever their labels, which are never read (:func:`calibrate_unlabelled`)."""
    if not runs:
        raise QbotLabError("calibrating detectors takes runs, got none")
    if not unlabelled and any(run.label != "none" for run in runs):
        raise QbotLabError("detectors are calibrated on healthy runs alone (class none)")
    sample_time = float(runs[0].t[1] - runs[0].t[0])
    if unlabelled:
        return {method: calibrate_unlabelled([robot_statistics(classifiers[method], run) for run in runs],
                                             sample_time, rate, hold)
                for method in DETECTING if method in classifiers}
    return {method: calibrate([statistic(classifiers[method], run) for run in runs], sample_time, rate, hold)
            for method in DETECTING if method in classifiers}
