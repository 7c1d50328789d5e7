"""The offline expert: fault classification by transmissibility residuals (paper Section 5, (5.18)-(5.20)).

A *hypothesis* is a fault class, optionally at one robot, with the transmissibility operators that hold under
it. Fitted on training runs of that hypothesis, each operator estimates a measured signal from others; under
the true hypothesis the residual (5.19) is small. The residual norm over a sliding window of ``w`` samples
(5.20) is computed per operator and added over a hypothesis' operators (with weights that put them on one
scale). Per sample, the decision is the class with the lowest norm; per run, the class with the lowest *mean*
norm over the run.

Two experts are built here:

* :func:`paper_expert`, faithful: one operator per class, qbot2's speed from qbot1's and qbot3's, identified on
  all that class's runs whatever the fault's location; raw residual norms.
* :func:`extended_expert`: first *where*, then *what*. Per follower robot, a healthy operator (its speed from
  its predecessor's, its yaw rate from both speeds), identified on runs in which that robot and its incoming
  link are healthy, locates the fault: the robot whose healthy residual is largest relative to its healthy
  level. At that robot, a bank of one hypothesis per class, each with two operators identified on that class's
  runs at that robot: the robot's speed from its predecessor's speed and its own yaw rate, and its yaw rate from
  both speeds; the delay hypothesis first re-aligns the predecessor's speed by the lag estimated from the data,
  searched only over lags seen in training. No operator uses the follower's speed: through the follower's
  inverse dynamics it explains any fault upstream (the reason the paper's operator cannot tell FDI from delay
  or motor faults at qbot2), so every hypothesis would look alike. FDI, unobservable in the outputs, is then
  the class left when neither a yaw signature (motor) nor a lag (delay) explains the deviation. A class that
  loses messages (dos) reads the predecessor's speed as the robot holds it, from the sequence numbers it
  records (:mod:`qbot_lab.diagnosis.operators.holds`), and is open only where those show a hold: without one its
  operators are the healthy ones, which match FDI's as closely as FDI's own.

On noise-free runs whose relations have modes longer than a FIR can hold (the CAV platoon), the bank's operators
are rational (:mod:`..operators.rational`), and the classes whose faults change no dynamics (FDI, delay)
use the healthy relation itself: FDI's residual is then the injected signal's response, delay's the healthy
relation's with the predecessor's speed realigned by the lag that explains the run best. That lag is fitted to
each run, so the delay hypothesis' norm carries a price (a weight chosen by validation).
"""

from __future__ import annotations

import copy

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from qbot_lab.diagnosis.operators.holds import hold_gate, hold_open, late_links
from qbot_lab.diagnosis.operators.rational import RationalTransmissibility
from qbot_lab.diagnosis.operators.fir import (
    FIRTransmissibility,
    check_runs,
    operator_from_json,
    operator_to_json,
)
from qbot_lab.diagnosis.pattern import label_of, pick
from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run, fault_member

__all__ = ["Site", "Evidence", "Hypothesis", "TransmissibilityExpert", "paper_expert", "extended_expert",
           "fault_target", "fault_targets", "LAG_WEIGHTS"]

#: The prices a lag-aware hypothesis' norm may carry (:func:`extended_expert`'s ``lag_weight``), for validation
#: to choose from: 1 to 16 in steps of 2^(1/4), since a novice's best price lies closer to 1 than an expert's.
LAG_WEIGHTS = tuple(round(2 ** (k / 4), 3) for k in range(17))


def fault_target(run: Run) -> int | None:
    """The member (1-based) whose signals a training run's fault enters: the faulty robot, or a faulty link's
    receiver (:func:`qbot_lab.runs.fault_member`)."""
    return fault_member(run.meta.get("fault", {}))


class Evidence(NamedTuple):
    """What a per-run decision reads: mean class norms (classes,), mean relative healthy norms (robots,), and the
    robot the fault is located at (None: the method does not locate)."""

    scores: np.ndarray
    healthy: np.ndarray
    located: int | None


class Site(NamedTuple):
    """Where a hypothesis holds: a fault class (``"healthy"`` for a localisation detector) at a member (1-based;
    None for anywhere). The key of a hypothesis' residual norm in the expert and in the novice."""

    label: str
    target: int | None

    def __str__(self) -> str:
        return self.label if self.target is None else f"{self.label}@{self.target}"


@dataclass
class Hypothesis:
    """A fault class at ``target`` (robot number, or None for anywhere) and the operators that hold under it.

    ``weights`` scale each operator's norm before they are added (default 1 each). A hypothesis whose operators
    read held speeds (lost messages) is open only where the receiver's record shows a hold of ``hold_gate``
    samples or more (:mod:`qbot_lab.diagnosis.operators.holds`; learnt by :meth:`fit`). ``healthy_relation``: the fault
    changes no dynamics (a message falsified or delayed), so the operators are the healthy relation at the
    target, fitted where it is healthy; a delay-aware one learns only its lags on the hypothesis' own runs.
    ``on_time``: the fault leaves the messages' timing alone, so the hypothesis is closed where the receiver's
    link delivers late (:func:`~qbot_lab.diagnosis.operators.holds.late_links`): a delay too short for the
    delay-aware operators' lag search is still no other class' fault.
    """

    label: str
    target: int | None
    operators: list
    weights: list[float] | None = None
    hold_gate: int | None = None
    healthy_relation: bool = False
    on_time: bool = False

    def __post_init__(self) -> None:
        if self.weights is None:
            self.weights = [1.0] * len(self.operators)

    def matches(self, run: Run) -> bool:
        """Whether ``run`` is a training run of this hypothesis."""
        return run.label == self.label and (self.target is None or fault_target(run) == self.target)

    @property
    def site(self) -> Site:
        """The class and member this hypothesis is about."""
        return Site(self.label, self.target)

    @property
    def name(self) -> str:
        """Its display name, ``class@member``."""
        return str(self.site)

    @property
    def priced(self) -> bool:
        """Whether its norm carries a lag's price: a healthy relation realigned by a lag fitted to each run
        (:func:`extended_expert`'s ``lag_weight``)."""
        return self.healthy_relation and any(op.lag_input is not None for op in self.operators)

    @property
    def reads_holds(self) -> bool:
        """Whether its operators read held speeds (``"h<i>"``), so that it is gated by the holds seen."""
        return any(name[0] == "h" for op in self.operators for name in op.inputs)

    def fit(self, runs: Sequence[Run], others: Sequence[Run] = (), healthy: Sequence[Run] = ()) -> None:
        """Identify the operators on ``runs`` (this hypothesis' own), or, with ``healthy_relation``, on
        ``healthy`` (runs in which the target is healthy); a hypothesis that reads held speeds also learns its
        gate from the holds on its link in ``runs`` and in ``others`` (runs of the other classes,
        :func:`qbot_lab.diagnosis.operators.holds.hold_gate`)."""
        for operator in self.operators:
            operator.fit(healthy if self.healthy_relation else runs)
            if self.healthy_relation and operator.lag_input is not None:
                operator.learn_lags(runs)
        if self.reads_holds:
            self.hold_gate = hold_gate([run.msg_seq for run in runs], [run.msg_seq for run in others], self.target)

    def open(self, run: Run, window: int, per_sample: bool = True, late: np.ndarray | None = None) -> np.ndarray:
        """Per sample, whether the hypothesis can hold, shape (N,): a hold of ``hold_gate`` samples or more
        within the last ``window`` + 1 samples (always, for a hypothesis that does not read holds), and, if
        ``on_time``, its link not late there (``late``: the run's :func:`late_links`, if already at hand). With
        ``per_sample`` False, once for the whole run: a hold anywhere, and the link late nowhere."""
        held = np.ones(run.samples, dtype=bool) if self.hold_gate is None else \
            hold_open(run.msg_seq, self.target, self.hold_gate, window)
        if self.on_time and late is None:
            late = late_links(run.msg_seq, window)
        punctual = ~late[self.target - 2] if self.on_time else np.ones(run.samples, dtype=bool)
        if per_sample:
            return held & punctual
        return np.full(run.samples, held.any() and punctual.all())

    def norm(self, run: Run, window: int) -> np.ndarray:
        """Weighted sum of the operators' windowed residual norms, shape (N,)."""
        total = np.zeros(run.samples)
        for operator, weight in zip(self.operators, self.weights):
            total = total + weight * operator.windowed_norm(run, window)
        return total


class TransmissibilityExpert:
    """Residual-norm classifier over a bank of hypotheses (scikit-learn shape: ``fit(runs) -> self``).

    Parameters
    ----------
    hypotheses : list of Hypothesis
        The bank, operators unfitted.
    window : int
        Width ``w`` of the sliding window of (5.20), in samples (paper: 100).
    detectors : list of Hypothesis, optional
        One healthy hypothesis per candidate robot (label ``"healthy"``, its ``target`` set): when given, the
        fault is first located at the robot whose healthy norm is largest relative to its healthy level, and
        only the hypotheses at that robot compete.
    lag_weight : float
        The price in the weights of its rational lag-aware hypotheses (:func:`extended_expert`), recorded so a
        novice can set its own in its place.
    """

    #: The decision on the whole residual pattern, where the bank has classes no operator explains (set by the
    #: model folder that holds one: :mod:`qbot_lab.diagnosis.pattern`); None: the lowest norm decides.
    pattern_ = None

    def __init__(self, hypotheses: list[Hypothesis], window: int = 100, detectors: list[Hypothesis] | None = None,
                 lag_weight: float = 1.0):
        self.hypotheses, self.window, self.detectors = hypotheses, window, detectors
        self.lag_weight = lag_weight

    @property
    def classes_(self) -> list[str]:
        """The fault classes, in first-appearance order of the bank."""
        return list(dict.fromkeys(h.label for h in getattr(self, "hypotheses_", self.hypotheses)))

    def fit(self, runs: Sequence[Run]) -> TransmissibilityExpert:
        """Identify every hypothesis' operators on the training runs that match it: fitted copies of the bank
        (``hypotheses_``, ``detectors_``); the hypotheses it was handed stay as they were."""
        self.hypotheses_ = copy.deepcopy(list(self.hypotheses))
        self.detectors_ = copy.deepcopy(list(self.detectors or []))
        longest = max(op.length for h in [*self.hypotheses_, *self.detectors_] for op in h.operators)
        check_runs(runs, need=longest + self.window + 1)
        for hypothesis in self.hypotheses_:
            own = [run for run in runs if hypothesis.matches(run)]
            if not own:
                raise QbotLabError(f"no training runs of {hypothesis.name}")
            healthy = [run for run in runs if fault_target(run) != hypothesis.target] \
                if hypothesis.healthy_relation else ()
            hypothesis.fit(own, [run for run in runs if run.label != hypothesis.label], healthy)
        self.detector_levels_ = []
        for detector in self.detectors_:
            healthy = [run for run in runs if fault_target(run) != detector.target]
            if not healthy:
                raise QbotLabError(f"no training runs in which qbot{detector.target} is healthy")
            detector.fit(healthy)
            self.detector_levels_.append(float(np.median([np.nanmean(detector.norm(r, self.window))
                                                          for r in healthy])))
        self.samples_ = runs[0].samples
        return self

    def _check(self, run: Run) -> None:
        if not hasattr(self, "samples_"):  # set by fit, or by from_json for a fitted expert
            raise QbotLabError("the expert is not fitted")
        longest = max(op.length for h in [*self.hypotheses_, *self.detectors_] for op in h.operators)
        check_runs([run], need=longest + self.window + 1)

    def to_json(self) -> dict:
        """The fitted expert as JSON values: every operator's taps, the detectors' levels."""
        if not hasattr(self, "hypotheses_"):
            raise QbotLabError("the expert is not fitted: nothing to save")
        def hyp(h: Hypothesis) -> dict:
            return {"label": h.label, "target": h.target, "weights": h.weights, "hold_gate": h.hold_gate,
                    "healthy_relation": h.healthy_relation, "on_time": h.on_time,
                    "operators": [_operator_json(op) for op in h.operators]}

        return {"kind": "qbot_lab.expert", "window": self.window, "lag_weight": self.lag_weight,
                "hypotheses": [hyp(h) for h in self.hypotheses_],
                "detectors": [hyp(h) for h in self.detectors_],
                "detector_levels": getattr(self, "detector_levels_", []), "samples": getattr(self, "samples_", None)}

    @classmethod
    def from_json(cls, data: dict) -> TransmissibilityExpert:
        """The inverse of :meth:`to_json`."""
        def hyp(h: dict) -> Hypothesis:
            return Hypothesis(h["label"], h["target"], [_operator(o) for o in h["operators"]], h["weights"],
                              h.get("hold_gate"), bool(h.get("healthy_relation", False)), bool(h.get("on_time", False)))

        try:
            hypotheses, detectors = [hyp(h) for h in data["hypotheses"]], [hyp(h) for h in data["detectors"]]
            expert = cls(hypotheses, window=int(data["window"]), detectors=detectors,
                         lag_weight=float(data.get("lag_weight", 1.0)))
            expert.hypotheses_, expert.detectors_ = hypotheses, detectors
            expert.detector_levels_ = [float(x) for x in data["detector_levels"]]
            if data["samples"] is not None:
                expert.samples_ = int(data["samples"])
        except (KeyError, TypeError, ValueError) as exc:
            raise QbotLabError(f"not a saved transmissibility expert: {exc}") from None
        return expert

    @property
    def parameter_count(self) -> int:
        """The bank's fitted coefficients, every hypothesis' and detector's operators (the model's size)."""
        banks = [*getattr(self, "hypotheses_", self.hypotheses), *getattr(self, "detectors_", self.detectors or [])]
        return sum(op.parameter_count for h in banks for op in h.operators)

    def anomaly(self, run: Run) -> np.ndarray:
        """Per detector robot, its healthy norm relative to its healthy level, shape (detectors, N)."""
        self._check(run)
        return np.stack([d.norm(run, self.window) / level for d, level in zip(self.detectors_, self.detector_levels_)])

    def class_norms(self, run: Run, target: int | None = None, per_sample: bool = True) -> np.ndarray:
        """Per class, the residual norm of its hypothesis (at ``target``, if the bank has several), (classes, N);
        infinite where no hypothesis of the class is open (:meth:`Hypothesis.open`): per sample, or, with
        ``per_sample`` False, over the whole run."""
        self._check(run)
        rows = []
        late = late_links(run.msg_seq, self.window) if any(h.on_time for h in self.hypotheses_) else None
        for label in self.classes_:
            candidates = [h for h in self.hypotheses_ if h.label == label and (target is None or h.target in
                                                                              (None, target))]
            # a class whose faults never enter the located robot cannot be the cause there
            norms = [np.where(h.open(run, self.window, per_sample, late), h.norm(run, self.window), np.inf)
                     for h in candidates]
            rows.append(np.min(norms, axis=0) if candidates else np.full(run.samples, np.inf))
        return np.stack(rows)

    def locate(self, run: Run, since: int = 0) -> int | None:
        """The robot the fault is located at (None without detectors), from the windows that begin at sample
        ``since`` or later."""
        if not self.detectors_:
            return None
        return self.detectors_[int(np.argmax(np.nanmean(self.anomaly(run)[:, since:], axis=1)))].target

    def run_scores(self, run: Run, since: int = 0) -> np.ndarray:
        """Per class, the mean residual norm over the run at the located robot: the per-run decision's basis;
        with ``since``, over the windows that begin at that sample or later."""
        return self.verdict(run, since)[0]

    def verdict(self, run: Run, since: int = 0) -> tuple[np.ndarray, int | None]:
        """The per-run decision's basis (:meth:`run_scores`) and the robot it is located at (:meth:`locate`)."""
        evidence = self.evidence(run, since)
        return evidence.scores, evidence.located

    def evidence(self, run: Run, since: int = 0) -> Evidence:
        """What the per-run decision reads (:mod:`qbot_lab.diagnosis.pattern`), over the windows that begin at
        sample ``since`` or later: the mean class norms at the located robot, every robot's mean healthy norm
        relative to its level, and that robot (none without detectors)."""
        healthy = np.nanmean(self.anomaly(run)[:, since:], axis=1) if self.detectors_ else np.zeros(0)
        target = self.detectors_[int(np.argmax(healthy))].target if self.detectors_ else None
        return Evidence(np.nanmean(self.class_norms(run, target, per_sample=False)[:, since:], axis=1), healthy,
                        target)

    def located_norms(self, run: Run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per sample, the class norms at the robot located on the window k .. k + w (classes, N), that robot
        (N,), and whether any detector's norm is defined there (N,)."""
        anomaly = self.anomaly(run)
        targets = [d.target for d in self.detectors_]
        per_target = np.stack([self.class_norms(run, t) for t in targets])  # (targets, classes, N)
        at = np.argmax(np.where(np.isnan(anomaly), -np.inf, anomaly), axis=0)
        return (per_target[at, :, np.arange(run.samples)].T, np.asarray(targets)[at],
                ~np.all(np.isnan(anomaly), axis=0))

    def site_decisions(self, run: Run) -> tuple[np.ndarray, np.ndarray]:
        """Per sample, the decided class (index into :attr:`classes_`, -1 where a norm is undefined) and the robot
        it is located at, both on the window k .. k + w, the robot located per sample."""
        norms, robots, located = self.located_norms(run)
        defined = ~np.any(np.isnan(norms), axis=0) & located
        return np.where(defined, self._pick(norms, run), -1), np.where(defined, robots, -1)

    def decisions(self, run: Run) -> np.ndarray:
        """Per-sample decisions (indices into :attr:`classes_`, -1 where a norm is undefined), located per run."""
        norms = self.class_norms(run, self.locate(run))
        return np.where(~np.any(np.isnan(norms), axis=0), self._pick(norms, run), -1)

    def _pick(self, norms: np.ndarray, run: Run) -> np.ndarray:
        """Per sample, the class decided from the class norms ``norms`` (classes, N): the lowest, or the pattern
        decision's (:mod:`qbot_lab.diagnosis.pattern`) with the healthy norms of the same windows."""
        healthy = None if self.pattern_ is None else np.nan_to_num(self.anomaly(run), nan=1.0)
        return pick(self.pattern_, np.where(np.isnan(norms), np.inf, norms), healthy)

    def predict(self, runs: Sequence[Run]) -> list[str]:
        """Per-run decisions (from the measured signals alone; a run's label is never read): the class with the
        lowest mean residual norm, or the pattern decision's (:mod:`qbot_lab.diagnosis.pattern`)."""
        return [label_of(self, self.evidence(run)) for run in runs]


def _operator_json(op) -> dict:
    """A fitted operator, FIR or rational, as JSON values."""
    return op.to_json() if isinstance(op, RationalTransmissibility) else operator_to_json(op)


def _operator(data: dict):
    """The inverse of :func:`_operator_json`."""
    return RationalTransmissibility.from_json(data) if data.get("kind") == "rational" else operator_from_json(data)


def paper_expert(classes: Sequence[str], d: int = 10, r: int = 10, ridge: float = 0.0,
                 window: int = 100) -> TransmissibilityExpert:
    """The paper's expert: per class, one operator estimating qbot2's speed from qbot1's and qbot3's."""
    return TransmissibilityExpert(
        [Hypothesis(c, None, [FIRTransmissibility("v2", ("v1", "v3"), d=d, r=r, ridge=ridge)]) for c in classes],
        window=window)


def _robot_operators(target: int, d: int, r: int, ridge: float, lag: bool, yaw: bool, max_lag: int,
                     reverse: bool = False, yaw_signal: str = "w", hold: bool = False, rational: int = 0):
    """The operators at a follower robot: its speed from its predecessor's (and its own yaw rate), and, with
    ``yaw``, its yaw rate from both speeds. ``reverse``: the predecessor's speed from the robot's instead (the
    inverse relation; better where the robot's own dynamics are slower than its zeros, see :func:`fit_experts`).
    ``yaw_signal``: the yaw channel, ``"w"`` (the encoders) or ``"g"`` (the gyro). ``hold``: the predecessor's
    speed as the robot holds it from its messages (``"h<target>"``, :mod:`..operators.holds`) in place of
    the speed itself, for faults that drop messages. ``rational`` > 0: rational operators of that order
    (:mod:`qbot_lab.diagnosis.operators.rational`, poles and zeros) in place of the FIRs (not for ``reverse``)."""
    sender = f"v{target - 1}"
    if reverse:
        return [FIRTransmissibility(sender, (f"v{target}",), d=d, r=r, ridge=ridge, max_lag=max_lag)]
    if hold:
        sender = f"h{target}"
    lag_input = sender if lag else None
    turn = f"{yaw_signal}{target}"
    speed_inputs = (sender, turn) if yaw else (sender,)
    if rational:
        return [RationalTransmissibility(output, inputs, na=rational, nb=rational, lag_input=lag_input,
                                         max_lag=max_lag)
                for output, inputs in [(f"v{target}", speed_inputs), *([(turn, (sender, f"v{target}"))] * yaw)]]
    operators = [FIRTransmissibility(f"v{target}", speed_inputs, d=d, r=r, ridge=ridge, lag_input=lag_input,
                                     max_lag=max_lag)]
    if yaw:
        operators.append(FIRTransmissibility(turn, (sender, f"v{target}"), d=d, r=r, ridge=ridge,
                                             lag_input=lag_input, lag_reference=f"v{target}", max_lag=max_lag))
    return operators


def extended_expert(classes: Sequence[str], robots: int = 3, d: int = 10, r: int = 10, ridge: float = 1e-6,
                    window: int = 100, max_lag: int = 40, track: float = 0.235, *, locate: bool = True,
                    yaw: bool = True, lag: bool = True, holding: Sequence[str] = ("delay",),
                    dropping: Sequence[str] = ("dos",),
                    targets: Mapping[str, Sequence[int]] | None = None,
                    reverse_detectors: Sequence[int] = (), yaw_signal: str = "w", rational: int = 0,
                    healthy_relation: Sequence[str] = (), lag_weight: float = 1.0) -> TransmissibilityExpert:
    """The extended expert (module docstring): locate the faulty robot, then a per-class bank at that robot.

    ``locate``, ``yaw`` and ``lag`` switch its three additions off one by one (for the ablation); ``holding``
    names the classes whose faults hold messages back, which get the lag-aware operator (and, with ``lag``, every
    other class but ``dropping``'s is closed where the receiver's link delivers late: :attr:`Hypothesis.on_time`);
    ``dropping``, those whose faults lose messages, which get operators on held speeds
    (:mod:`qbot_lab.diagnosis.operators.holds`). Yaw-rate norms
    are weighted by ``track / 2`` (m), which turns rad/s into the m/s of the wheel-speed difference that
    causes them, so speed and yaw channels add up on one scale. ``targets`` lists, per class, the robots its
    fault can enter (default: every follower); :func:`fault_targets` reads them off training runs.
    ``reverse_detectors``: robots whose healthy detector runs the inverse relation (speed only). ``yaw_signal``
    names the yaw channel the operators use (``"w"``: the encoders, ``"g"``: the gyro; see
    :class:`qbot_lab.data.platforms.Platform`). ``rational`` > 0: the hypotheses' operators are rational, of that
    order (:mod:`qbot_lab.diagnosis.operators.rational`); ``healthy_relation`` names the classes whose faults change no
    dynamics (their operators are the healthy relation, :class:`Hypothesis`); ``lag_weight`` multiplies the norm
    of such a hypothesis if it is lag-aware (:attr:`Hypothesis.priced`): its lag is fitted to each run, which
    lowers its residual on other classes' runs too, and the weight is that freedom's price (chosen by
    validation: :func:`~qbot_lab.diagnosis.expert.fitting.fit_experts`).
    """
    if healthy_relation and not rational:
        raise QbotLabError("extended_expert: healthy_relation needs rational operators (rational > 0)")
    weights = [1.0, track / 2] if yaw else [1.0]
    every = range(2, robots + 1)
    where = {label: list(targets[label]) if targets else list(every) for label in classes}
    hypotheses = [Hypothesis(label, target, _robot_operators(target, d, r, ridge, lag and label in holding, yaw,
                                                             max_lag, yaw_signal=yaw_signal, hold=label in dropping,
                                                             rational=rational),
                             weights, healthy_relation=label in healthy_relation,
                             on_time=lag and label not in holding and label not in dropping)
                  for label in classes for target in where[label]]
    for hypothesis in hypotheses:
        if hypothesis.priced:
            hypothesis.weights = [w * lag_weight for w in weights]
    watched = sorted({t for ts in where.values() for t in ts})
    detectors = [Hypothesis("healthy", target, _robot_operators(target, d, r, ridge, False, yaw, max_lag,
                                                                reverse=target in reverse_detectors,
                                                                yaw_signal=yaw_signal),
                            [1.0] if target in reverse_detectors else weights)
                 for target in watched] if locate else None
    return TransmissibilityExpert(hypotheses, window=window, detectors=detectors, lag_weight=lag_weight)


def fault_targets(runs: Sequence[Run]) -> dict[str, list[int]]:
    """Per class, the robots its faults enter in ``runs`` (sorted)."""
    found: dict[str, set[int]] = {}
    for run in runs:
        target = fault_target(run)
        if target is not None:
            found.setdefault(run.label, set()).add(target)
    return {label: sorted(ts) for label, ts in found.items()}
