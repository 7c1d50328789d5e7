"""The online classifier: fed one 0.1 s sample at a time, it returns the current decision and the class norms.

It runs the novice's networks in numpy on ring buffers of the samples they read (back to the oldest) and of the
last ``window + 1`` squared residuals, so a step costs a handful of small matrix products and never looks at a
future sample. Its decisions equal :meth:`qbot_lab.diagnosis.novice.causal.Novice.decisions` on the whole run (but
for ties at rounding level, which a platoon at rest can give networks with a linear path).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from qbot_lab.diagnosis.expert.classifier import Site
from qbot_lab.diagnosis.open_set import DEFAULT_ALPHA, UNKNOWN, Rejector, check_alpha, fit_rejector
from qbot_lab.diagnosis.pattern import pick, residual_pattern
from qbot_lab.diagnosis.operators.fir import check_runs
from qbot_lab.diagnosis.operators.holds import HoldReader, LateWatch
from qbot_lab.errors import QbotLabError
from qbot_lab.diagnosis.novice.causal import Novice
from qbot_lab.runs import Run

__all__ = ["OnlineDecision", "OnlineClassifier", "online_patterns", "calibrate_online_rejector", "step_times"]


@dataclass(frozen=True)
class OnlineDecision:
    """One step's output: the decided class, its index, every class's residual norm, the located robot, with a
    calibrated detector whether a fault has been detected by now, and with an unknown answer whether the fault
    fits none of the known classes (each None without one)."""

    label: str
    index: int
    norms: np.ndarray
    robot: int
    detected: bool | None = None
    unknown: bool | None = None


class OnlineClassifier:
    """Streaming fault classification with a trained :class:`Novice`, for one run or ``runs`` runs at once.

    A step writes the new sample into a doubled ring buffer (so the samples back to the oldest a network reads
    are always one contiguous slice), gathers every network's inputs with a precomputed index table shifted by
    the ring's phase, runs the ensemble in float32 (the precision it was trained in; its input scaling folded
    into the first layer) into preallocated layer buffers, and keeps the last ``window + 1`` squared residuals in
    a ring (per lag, for a delay-aware network, beside a ring of its past estimates): no array is allocated per
    step but the small decision it returns. Runs stepped together share every matrix product (the weights are
    read once per step for all of them), and so do networks that are copies of one another (a novice slid along
    a longer platoon): a step reads each distinct network's weights once, however many members use it.

    Parameters
    ----------
    novice : Novice
        Trained and calibrated.
    robots : int
        Robots in the platoon (the sample size of :meth:`step`).
    runs : int
        Runs stepped together by :meth:`step_runs`.
    detector : Detector, optional
        A calibrated detector (:mod:`qbot_lab.diagnosis.detection`): each step then says whether a fault has been
        detected, at the sample :func:`~qbot_lab.diagnosis.detection.first_alarm` finds on the whole run.
    rejector : Rejector, optional
        The online unknown answer (:func:`calibrate_online_rejector`): once a run's
        ``evidence`` samples are in, :attr:`unknown` says whether its residual pattern fits none of the known
        classes (``unknown@member``).
    evidence : int
        Samples a run's residual pattern (:meth:`patterns`, what the unknown answer judges) is averaged over: those
        from its alarm on (from the first full window, without a detector); 0: none kept.
    """

    def __init__(self, novice: Novice, robots: int = 3, runs: int = 1, detector=None, rejector=None,
                 evidence: int = 0):
        if rejector is not None and evidence < 1:
            raise QbotLabError("an online unknown answer needs the evidence samples it was calibrated on")
        self.detector, self.rejector, self.evidence = detector, rejector, int(evidence)
        net = novice.net
        self.classes = novice.classes_
        self._pattern = novice.pattern_  # the decision on the whole residual pattern, None for the lowest norm
        self.window, self.robots, self.runs = novice.params.window, robots, runs
        ages = novice.params.ages
        self.span = span = int(ages.max()) + 1  # the samples the ring holds
        f32 = np.float32
        weights = [w.detach().numpy().astype(np.float64) for w in net.weights]
        biases = [b.detach().numpy().astype(np.float64) for b in net.biases]
        # the input scaling folded into the first layer: ((x - m) / s) W + b = x (W / s) + (b - (m / s) W)
        mean, std = net.x_mean.numpy().astype(np.float64), net.x_std.numpy().astype(np.float64)
        biases[0] = biases[0] - (mean / std) @ weights[0]
        weights[0] = weights[0] / std.transpose(0, 2, 1)
        linear_path = None
        if net.linear is not None:  # the linear path, folded alike; its constant joins the last layer's bias
            linear = net.linear.detach().numpy().astype(np.float64)
            biases[-1] = biases[-1] - (mean / std) @ linear
            linear_path = (linear / std.transpose(0, 2, 1)).astype(f32)
        weights, biases = [w.astype(f32) for w in weights], [b.astype(f32) for b in biases]
        order, self._blocks = _shared_blocks(weights, biases, linear_path)
        self._weights = [w for block in self._blocks for w in block.weights]  # what a step reads, once each
        specs = [novice.specs[g] for g in order]  # the networks from here on: copies side by side, by block
        # per (network, run), flattened: every per-network array below is 1-D, as contiguous as for one run
        self._y_mean = np.repeat(net.y_mean.numpy()[order, 0, 0].astype(np.float64), runs)
        self._y_std = np.repeat(net.y_std.numpy()[order, 0, 0].astype(np.float64), runs)
        # the channels: speeds, encoders' and gyro's yaw rates, held speeds (row "h1" unused: qbot1 holds none)
        index = {f"{kind}{i + 1}": k * robots + i for k, kind in enumerate("vwgh") for i in range(robots)}
        self.needs_gyro = any(name[0] == "g" for spec in novice.specs for name in (spec.output, *spec.inputs))
        #: whether :meth:`step` needs the message sequence numbers (the model reads held speeds)
        self.needs_seq = any(name[0] == "h" for spec in novice.specs for name in spec.inputs) or bool(novice.gates)
        inputs = np.array([[index[name] for name in spec.inputs] for spec in specs])
        outputs = np.array([index[spec.output] for spec in specs])
        networks = len(outputs)
        self._outputs = (outputs[:, None] * runs + np.arange(runs)).ravel()  # into the latest sample, flattened
        # ring[c, p, r] and ring[c, p + span, r] both hold run r's sample written at phase p: the samples that
        # end at phase p are ring[c, p + 1 : p + 1 + span], oldest first; the networks read those of their ages
        base = (inputs[:, :, None] * (2 * span) + 1 + (span - 1 - ages)).reshape(networks, -1)
        self._gather = base[:, None, :] * runs + np.arange(runs)[None, :, None]  # at phase 0; phase p adds p * runs
        self._index = np.zeros_like(self._gather)
        self._x = np.zeros((networks, runs, base.shape[1]), dtype=f32)
        last_layer = np.zeros((networks, runs, 1), dtype=f32)
        for block in self._blocks:
            block.bind(self._x, last_layer, runs)
        self._last_layer = last_layer.reshape(-1)  # the estimates, scaled
        self._estimate = np.zeros(networks * runs)
        self._observed = np.zeros(networks * runs)
        self._residual = np.zeros(networks * runs)
        self._sums = np.zeros(networks * runs)
        self._sums_by_run = self._sums.reshape(networks, runs)
        groups = list(dict.fromkeys(spec.site for spec in novice.specs))
        self._group_of = np.zeros((len(groups), networks))
        for g, source in enumerate(order):
            self._group_of[groups.index(specs[g].site), g] = novice.weights[source]
        self._norms = np.zeros((len(groups) + 1, runs))  # and a last row, infinite: a class that never
        self._norms[-1] = np.inf  # enters a robot (the CAV platoon's motor fault, but at vehicle 2)
        self._group_norms = self._norms[:-1]
        self._targets = np.asarray(novice.detector_targets)
        self._detector_rows = np.array([groups.index(d) for d in novice.detectors])
        self._levels = np.asarray(novice.detector_levels_, dtype=float)[:, None]
        self._anomaly = np.zeros((len(self._detector_rows), runs))
        # each robot's statistic as the detector sees it (its weight)
        self._watched = None if detector is None else detector.factors(len(self._detector_rows))
        self._class_rows = np.array([[groups.index(Site(c, t)) if Site(c, t) in groups else len(groups)
                                      for t in self._targets] for c in self.classes])
        self._ring = np.zeros((4 * robots, 2 * span, runs), dtype=f32)
        self._ring_flat = self._ring.reshape(-1)
        self._latest = np.zeros((4 * robots, runs))
        self._latest_flat = self._latest.reshape(-1)
        self._squares = np.zeros((networks * runs, self.window + 1))
        self._columns = np.arange(runs)
        self._init_realigned(specs, runs)
        self._holds = HoldReader((robots - 1, runs))
        self._excess = np.zeros((self.window + 1, robots - 1, runs))  # the window's excess ages, a ring
        gated = list(novice.gates.items())  # a gated hypothesis' row, its link (0-based) and its gate
        self._gated_rows = np.array([groups.index(site) for site, _ in gated], dtype=int)
        self._gated_links = np.array([site.target - 2 for site, _ in gated], dtype=int)
        self._gates = np.array([gate for _, gate in gated], dtype=float)[:, None]
        self._on_time_rows = np.array([groups.index(site) for site in novice.on_time], dtype=int)
        self._on_time_links = np.array([site.target - 2 for site in novice.on_time], dtype=int)
        self._late = LateWatch(robots - 1, runs, self.window)
        self.reset()

    def _init_realigned(self, specs, runs: int) -> None:
        """Buffers of the delay-aware networks (:attr:`~qbot_lab.diagnosis.novice.causal.OperatorSpec.lags`): a ring of
        each one's past estimates, long enough for its longest lag, and a ring of ``window + 1`` squared residuals
        per lag, so its norm is the smallest over its lags, as
        :func:`~qbot_lab.diagnosis.novice.causal.realigned_norm`."""
        lagged = [g for g, spec in enumerate(specs) if spec.lags is not None]
        self._realigned = (np.array(lagged, dtype=int)[:, None] * runs + np.arange(runs)).ravel()
        spans = [range(specs[g].lags[0], specs[g].lags[1] + 1) for g in lagged]
        width = max((len(span) for span in spans), default=0)  # shorter ranges repeat their last lag
        table = np.array([[span[min(i, len(span) - 1)] for i in range(width)] for span in spans], dtype=int)
        self._lag_table = np.repeat(table.reshape(len(lagged), width), runs, axis=0)  # (lagged * runs, width)
        self._past_length = int(self._lag_table.max(initial=0)) + 1
        self._past = np.zeros((len(self._realigned), self._past_length))
        self._past_rows = np.arange(len(self._realigned))[:, None] * self._past_length
        self._past_index = np.zeros_like(self._lag_table)
        self._delayed = np.zeros(self._lag_table.shape)
        self._lag_squares = np.zeros(self._lag_table.shape + (self.window + 1,))
        self._lag_sums = np.zeros(self._lag_table.shape)
        self._lagged_estimate = np.zeros(len(self._realigned))
        self._lagged_observed = np.zeros((len(self._realigned), 1))
        self._lag_norms = np.zeros(len(self._realigned))

    def reset(self) -> None:
        """Forget everything: the platoon starts at rest."""
        self._ring[...] = 0.0
        self._squares[...] = 0.0
        self._past[...] = 0.0
        self._lag_squares[...] = 0.0
        self._holds.reset()
        self._excess[...] = 0.0
        self._late.reset()
        self._late_now = np.zeros((self.robots - 1, self.runs), dtype=bool)  # each link late at this sample
        self._k = 0
        self._above = np.zeros(self.runs, dtype=int)  # samples in a row the statistic has held the threshold
        self._alarm = np.full(self.runs, -1)  # the sample of each run's first alarm, -1 before it
        self._evidence_sums = np.zeros_like(self._norms)  # each norm's sum over the evidence samples so far
        self._evidence_count = np.zeros(self.runs, dtype=int)
        self._unknown = np.zeros(self.runs, dtype=bool)  # each run's answer, judged once its evidence is in
        self._judged = np.zeros(self.runs, dtype=bool)

    def step(self, v: np.ndarray, yaw_rate: np.ndarray, gyro: np.ndarray | None = None,
             seq: np.ndarray | None = None) -> OnlineDecision:
        """Take one sample of one run (forward speeds in m/s, the encoders' and the gyro's yaw rates in rad/s, one
        per robot; the sequence numbers of the messages the followers hold, one per follower, as
        :attr:`qbot_lab.runs.Run.msg_seq`) and decide. ``gyro`` may be left out by a model whose networks do not
        read it, ``seq`` by one that does not read held speeds (:attr:`needs_seq`); without ``seq``, no link
        counts as late (:func:`~qbot_lab.diagnosis.operators.holds.late_links`)."""
        if self.runs != 1:
            raise QbotLabError(f"this classifier steps {self.runs} runs together: use step_runs")
        self._forward(v, yaw_rate, gyro, seq)
        located = int(np.argmax(self._anomaly.reshape(-1)))
        class_norms = self._norms.reshape(-1)[self._class_rows[:, located]]
        index = int(np.argmin(class_norms)) if self._pattern is None else \
            int(self._pattern.indices(class_norms[:, None], self._anomaly)[0])
        detected = None if self.detector is None else bool(self._alarm[0] >= 0)
        unknown = None if self.rejector is None else bool(self.unknown[0])
        return OnlineDecision(self.classes[index], index, class_norms, int(self._targets[located]), detected,
                              unknown)

    @property
    def evidence_ready(self) -> np.ndarray:
        """Per run, whether its residual pattern holds all its :attr:`evidence` samples (then it is fixed)."""
        return self._evidence_count >= max(self.evidence, 1)

    @property
    def unknown(self) -> np.ndarray:
        """Per run, whether the unknown answer judged its evidence to fit none of the known classes (False before
        its evidence is in, and without a rejector); judged once per run, the pattern being fixed from then."""
        if self.rejector is not None:
            fresh = self.evidence_ready & ~self._judged
            if fresh.any():
                decided, rows = self.patterns()
                answers = self.rejector.answers([decided[r] for r in np.flatnonzero(fresh)], rows[fresh])
                self._unknown[fresh] = [answer == UNKNOWN for answer in answers]
                self._judged |= fresh
        return self._unknown.copy()

    def patterns(self) -> tuple[list[str], np.ndarray]:
        """Per run, the class decided on its evidence samples and its residual pattern there, (runs, classes +
        robots): :func:`qbot_lab.diagnosis.open_set.residual_pattern` of the mean class norms at the robot whose
        mean relative healthy norm is largest and of every robot's, as the per-run pattern is of the whole run."""
        with np.errstate(invalid="ignore", divide="ignore"):
            means = self._evidence_sums / self._evidence_count
        anomaly = means[self._detector_rows] / self._levels
        located = np.argmax(anomaly, axis=0)
        scores = means[self._class_rows[:, located], self._columns]  # (classes, runs)
        decided = [self.classes[i] for i in pick(self._pattern, scores, anomaly)]
        return decided, np.stack([residual_pattern(scores[:, r], anomaly[:, r]) for r in range(self.runs)])

    @property
    def alarms(self) -> np.ndarray:
        """Per run, the sample of its first alarm (-1: none yet, or no detector)."""
        return self._alarm.copy()

    def step_runs(self, v: np.ndarray, yaw_rate: np.ndarray, gyro: np.ndarray | None = None,
                  seq: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Take one sample of every run (arrays (runs, robots), ``seq`` (runs, robots - 1); or (robots,) and
        (robots - 1,) for one run) and decide: the class indices (runs,), the located robots (runs,) and the class
        norms (classes, runs)."""
        self._forward(v, yaw_rate, gyro, seq)
        located = np.argmax(self._anomaly, axis=0)
        class_norms = self._norms[self._class_rows[:, located], self._columns]
        return pick(self._pattern, class_norms, self._anomaly), self._targets[located], class_norms

    def _forward(self, v: np.ndarray, yaw_rate: np.ndarray, gyro: np.ndarray | None,
                 seq: np.ndarray | None) -> None:
        """Write the sample, run the networks and update every norm and anomaly score, in place."""
        robots, span = self.robots, self.span
        phase = self._k % span
        latest = self._latest
        latest[:robots], latest[robots : 2 * robots] = np.atleast_2d(v).T, np.atleast_2d(yaw_rate).T
        if gyro is not None:
            latest[2 * robots : 3 * robots] = np.atleast_2d(gyro).T
        elif self.needs_gyro:
            raise QbotLabError("this model's networks read the gyro: pass step(v, yaw_rate, gyro)")
        if self.needs_seq:
            if seq is None:
                raise QbotLabError("this model reads held speeds: pass the followers' message sequence numbers (seq)")
            latest[3 * robots + 1 :] = self._holds.step(latest[: robots - 1], np.atleast_2d(seq).T)
            self._excess[self._k % (self.window + 1)] = self._holds.excess
        if seq is not None and len(self._on_time_rows):
            self._late_now = self._late.step(np.atleast_2d(seq).T)
        self._ring[:, phase] = latest
        self._ring[:, phase + span] = latest
        np.add(self._gather, phase * self.runs, out=self._index)
        np.take(self._ring_flat, self._index, out=self._x, mode="clip")  # "raise" would buffer
        for block in self._blocks:
            block.forward()
        estimate, residual = self._estimate, self._residual
        np.multiply(self._last_layer, self._y_std, out=estimate)
        np.add(estimate, self._y_mean, out=estimate)
        np.take(self._latest_flat, self._outputs, out=self._observed, mode="clip")
        np.subtract(self._observed, estimate, out=residual)
        np.square(residual, out=self._squares[:, self._k % (self.window + 1)])
        np.sum(self._squares, axis=1, out=self._sums)
        np.sqrt(self._sums, out=self._sums)
        if len(self._realigned):
            self._realigned_norms()
        self._k += 1
        np.matmul(self._group_of, self._sums_by_run, out=self._group_norms)
        if len(self._gated_rows):  # a gated hypothesis is closed where its link showed no hold long enough
            opened = self._excess.max(axis=0)[self._gated_links] >= self._gates
            self._norms[self._gated_rows] = np.where(opened, self._norms[self._gated_rows], np.inf)
        if len(self._on_time_rows) and self._late_now.any():  # on-time hypotheses closed where their link is late
            late = self._late_now[self._on_time_links]
            self._norms[self._on_time_rows] = np.where(late, np.inf, self._norms[self._on_time_rows])
        np.take(self._norms, self._detector_rows, axis=0, out=self._anomaly, mode="clip")
        np.divide(self._anomaly, self._levels, out=self._anomaly)
        if self.detector is not None and self._k > self.window:  # a full window ends at this sample
            above = (self._anomaly * self._watched).max(axis=0) >= self.detector.threshold
            self._above = np.where(above, self._above + 1, 0)
            self._alarm = np.where((self._alarm < 0) & (self._above >= self.detector.hold), self._k - 1,
                                   self._alarm)
        if self.evidence:
            started = self._alarm >= 0 if self.detector is not None else np.full(self.runs, self._k > self.window)
            counted = started & (self._evidence_count < self.evidence)
            self._evidence_sums[:, counted] += self._norms[:, counted]
            self._evidence_count += counted

    def _realigned_norms(self) -> None:
        """The delay-aware networks' norms (into the norms of this step): per lag, the residual against the
        estimate that many samples back (the first estimate before the run began), windowed; the smallest."""
        k, length = self._k, self._past_length
        estimate = self._lagged_estimate
        np.take(self._estimate, self._realigned, out=estimate)
        if k == 0:
            self._past[...] = estimate[:, None]
        else:
            self._past[:, k % length] = estimate
        np.subtract(k, self._lag_table, out=self._past_index)
        np.mod(self._past_index, length, out=self._past_index)
        np.add(self._past_index, self._past_rows, out=self._past_index)
        np.take(self._past, self._past_index, out=self._delayed)
        np.take(self._observed, self._realigned, out=self._lagged_observed[:, 0])
        np.subtract(self._lagged_observed, self._delayed, out=self._delayed)
        np.square(self._delayed, out=self._lag_squares[:, :, k % (self.window + 1)])
        np.sum(self._lag_squares, axis=2, out=self._lag_sums)
        np.min(self._lag_sums, axis=1, out=self._lag_norms)
        np.sqrt(self._lag_norms, out=self._lag_norms)
        self._sums[self._realigned] = self._lag_norms


class _Block:
    """Networks that share their weights ``copies`` times over (a novice slid along a platoon: :mod:`.sliding`).
    Each layer is one stacked product whose weights are broadcast over the copies (a stride-0 view): every copy
    is its own small product, but they read the same weights while they sit in the cache, so a step reads each
    distinct weight from memory once however many members use it. ``start``: its first network in the
    classifier's order, from which its ``distinct * copies`` networks lie side by side, copies of one together."""

    def __init__(self, start: int, copies: int, weights: list, biases: list, linear):
        self.start, self.copies, self.distinct = start, copies, len(weights[0])
        self.weights = weights  # the distinct networks' arrays, (distinct, fan in, fan out)
        shape = (self.distinct, copies)
        self._weights = [np.broadcast_to(w[:, None], shape + w.shape[1:]) for w in weights]
        self._biases = [b[:, None] for b in biases]
        self._linear = None if linear is None else np.broadcast_to(linear[:, None], shape + linear.shape[1:])

    def bind(self, x: np.ndarray, last_layer: np.ndarray, runs: int) -> None:
        """Take views of the classifier's input windows (networks, runs, F) and scaled estimates (networks, runs,
        1), and make the layer buffers the step writes into."""
        shape, end = (self.distinct, self.copies, runs), self.start + self.distinct * self.copies
        self.x = x[self.start : end].reshape(shape + x.shape[2:])
        hidden = [np.zeros(shape + (w.shape[2],), dtype=np.float32) for w in self.weights[:-1]]
        self.layers = [*hidden, last_layer[self.start : end].reshape(shape + (1,))]
        self.linear_out = None if self._linear is None else np.zeros_like(self.layers[-1])

    def forward(self) -> None:
        """Every layer in place, tanh between them; the linear path added to the last."""
        h, last = self.x, len(self._weights) - 1
        for i, (w, b, out) in enumerate(zip(self._weights, self._biases, self.layers)):
            np.matmul(h, w, out=out)
            np.add(out, b, out=out)
            if i < last:
                np.tanh(out, out=out)
            h = out
        if self._linear is not None:
            np.matmul(self.x, self._linear, out=self.linear_out)
            np.add(h, self.linear_out, out=h)


def _shared_blocks(weights: list, biases: list, linear) -> tuple[list[int], list[_Block]]:
    """The networks' order for stepping (each distinct network's copies side by side, grouped by how many copies
    they have) and its blocks. Networks are copies when every folded weight is bit-equal."""
    layers = [*weights, *biases, *([] if linear is None else [linear])]
    copies: dict[bytes, list[int]] = {}
    for g in range(len(weights[0])):
        copies.setdefault(b"".join(a[g].tobytes() for a in layers), []).append(g)
    order, blocks = [], []
    for count in sorted({len(group) for group in copies.values()}):
        first = [group[0] for group in copies.values() if len(group) == count]
        blocks.append(_Block(len(order), count, [w[first] for w in weights], [b[first] for b in biases],
                             None if linear is None else linear[first]))
        order += [g for group in copies.values() if len(group) == count for g in group]
    return order, blocks


def online_patterns(novice: Novice, runs: Sequence[Run], detector: Any = None,
                    evidence: int = 20) -> tuple[list[str], np.ndarray]:
    """``runs`` streamed through the novice's online classifier, all together: per run whose ``evidence`` samples
    after its alarm (after its first full window, without a ``detector``) come before its end, the class decided
    on them and its residual pattern there (:meth:`OnlineClassifier.patterns`), what the closed loop's drivers
    judge; the other runs are left out."""
    samples = check_runs(runs)
    online = OnlineClassifier(novice, runs[0].robots, runs=len(runs), detector=detector, evidence=evidence)
    v, yaw = np.stack([r.v for r in runs]), np.stack([r.yaw_rate for r in runs])
    gyro = np.stack([r.gyro for r in runs]) if all(r.gyro is not None for r in runs) else None
    seq = np.stack([r.msg_seq for r in runs])
    for k in range(samples):
        online.step_runs(v[:, :, k], yaw[:, :, k], None if gyro is None else gyro[:, :, k], seq=seq[:, :, k])
    decided, rows = online.patterns()
    ready = online.evidence_ready
    return [label for label, keep in zip(decided, ready) if keep], rows[ready]


def calibrate_online_rejector(novice: Novice, runs: Sequence[Run], detector: Any = None, evidence: int = 20,
                              alpha: float = DEFAULT_ALPHA, folds: int = 5) -> Rejector:
    """The online unknown answer of ``novice``: :func:`~qbot_lab.diagnosis.open_set.fit_rejector` on the
    :func:`online_patterns` of held-out runs of its known classes (their labels are not read), so that it is
    calibrated on the evidence it judges."""
    check_alpha(alpha)
    decided, evidence_rows = online_patterns(novice, runs, detector, evidence)
    if len(decided) < folds:
        raise QbotLabError(f"calibrating the online unknown answer needs at least {folds} known runs detected "
                           f"{evidence} samples before their end, got {len(decided)}")
    return fit_rejector(decided, evidence_rows, alpha, folds=folds)


def step_times(novice: Novice, run) -> np.ndarray:
    """Wall time of every step (s) of a fresh classifier fed ``run`` one sample at a time, with its message
    record as a closed loop feeds it (on however many threads numpy is given: set them before calling)."""
    import time

    online = OnlineClassifier(novice, run.robots)
    times = np.empty(run.samples)
    for k in range(run.samples):
        begin = time.perf_counter()
        online.step(run.v[:, k], run.yaw_rate[:, k], run.gyro[:, k], run.msg_seq[:, k])
        times[k] = time.perf_counter() - begin
    return times
