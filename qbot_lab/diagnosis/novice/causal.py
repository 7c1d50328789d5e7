"""The novice: causal neural networks that imitate the transmissibility expert's estimates (paper Section 6).

The expert's every operator (a signal of one robot estimated from others, per hypothesis: class and robot, and
the healthy operators that locate the fault) gets a network that estimates the same signal from the *past and
present* samples of the same input signals only: a window of ``history`` samples ending at k. All networks have
the paper's shape by default (6 hidden layers of 128, a scaling layer, a linear regression output) and are
trained together as one ensemble (batched matrix products), with input and output scaling learned from the
training data and saved with the model. The online decision is the expert's rule on the networks' residuals
(6.1) with a causal window: E(k) = sqrt(sum over the last ``window`` + 1 samples of e^2), the per-robot healthy
norms locate the fault, and the lowest class norm at that robot decides.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.diagnosis.expert.classifier import LAG_WEIGHTS, Evidence, Site, TransmissibilityExpert, fault_target
from qbot_lab.diagnosis.operators.holds import hold_open, late_links
from qbot_lab.diagnosis.operators.fir import check_runs, searched_lags, shift, signal
from qbot_lab.diagnosis.pattern import label_of, pick
from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run, write_bytes

__all__ = ["OperatorSpec", "operator_specs", "expert_targets", "causal_windows", "causal_norm", "realigned_norm",
           "Novice", "CheckpointError", "NoviceParams"]


#: Checkpoint names of a model folder before the DAgger novice had one name (``dagger``) everywhere.
LEGACY_CHECKPOINTS = {"dagger": "novice"}


class CheckpointError(QbotLabError):
    """A model checkpoint that is missing, corrupt, foreign or of another shape."""


@dataclass(frozen=True)
class OperatorSpec:
    """One network: which expert operator it imitates.

    ``group`` names the hypothesis (``class@member``) or detector (``healthy@member``) it belongs to, for people;
    the code finds a network's hypothesis by its :attr:`site`. ``hold_gate``: its hypothesis' gate
    (:attr:`qbot_lab.diagnosis.expert.classifier.Hypothesis.hold_gate`), None for an ungated one. ``priced``: its
    hypothesis' norm carries a lag's price (the expert's rational lag-aware hypotheses, whose ``weight`` here
    leaves it out): the novice sets its own (:meth:`Novice.calibrate`). ``lags``: a delay-aware network
    (:attr:`~qbot_lab.diagnosis.operators.rational.RationalTransmissibility.realigns_estimate`) imitates its operator at
    lag 0, and its norm is, per window, the smallest over these lags (low, high; samples) of the residual against
    its own estimate delayed by the lag (:func:`realigned_norm`), as the expert's; None for any other network.
    ``on_time``: its hypothesis is closed where the receiver's link delivers late
    (:attr:`~qbot_lab.diagnosis.expert.classifier.Hypothesis.on_time`).
    """

    group: str
    label: str
    target: int
    output: str
    inputs: tuple[str, ...]
    weight: float
    hold_gate: int | None = None
    priced: bool = False
    lags: tuple[int, int] | None = None
    on_time: bool = False

    @property
    def site(self) -> Site:
        """The hypothesis or detector (class, member) this network belongs to."""
        return Site(self.label, self.target)


def operator_specs(expert: TransmissibilityExpert) -> list[OperatorSpec]:
    """The networks a novice needs to imitate ``expert`` (its hypotheses, then its detectors)."""
    specs = []
    for hypothesis in [*expert.hypotheses_, *expert.detectors_]:
        priced = hypothesis.priced
        price = expert.lag_weight if priced else 1.0
        for operator, weight in zip(hypothesis.operators, hypothesis.weights):
            lags = searched_lags(operator) if operator.realigns_estimate else None
            specs.append(OperatorSpec(hypothesis.name, hypothesis.label, hypothesis.target, operator.output,
                                      operator.inputs, float(weight) / price, hypothesis.hold_gate, priced,
                                      None if lags is None else tuple(int(x) for x in lags), hypothesis.on_time))
    return specs


def expert_targets(expert: TransmissibilityExpert, run: Run) -> np.ndarray:
    """Every operator's estimate on ``run``, shape (networks, N), at lag 0 for an operator that realigns its
    estimate (the network's norm searches the lag); NaN where the noncausal estimate is undefined."""
    rows = []
    for hypothesis in [*expert.hypotheses_, *expert.detectors_]:
        for operator in hypothesis.operators:
            rows.append(operator.estimate(run) if operator.realigns_estimate else operator.predict(run)[0])
    return np.stack(rows)


def causal_windows(run: Run, specs: Sequence[OperatorSpec], ages: Sequence[int],
                   samples: np.ndarray | None = None) -> np.ndarray:
    """Inputs of every network at every sample, or at the ``samples`` (indices) alone: its input signals ``ages``
    samples before it (oldest first, as :attr:`NoviceParams.ages`), zeros before t = 0 (the platoon starts at
    rest). Shape (networks, N or len(samples), inputs * len(ages))."""
    ages = np.asarray(ages, dtype=int)
    span = int(ages.max()) + 1
    windows: dict[str, np.ndarray] = {}  # per input signal: networks share them

    def of(name: str) -> np.ndarray:
        if name not in windows:
            padded = np.concatenate([np.zeros(span - 1), signal(run, name)])
            window = np.lib.stride_tricks.sliding_window_view(padded, span)
            window = window if samples is None else window[samples]
            windows[name] = window if span == len(ages) else window[:, span - 1 - ages]
        return windows[name]

    return np.stack([np.concatenate([of(name) for name in spec.inputs], axis=1) for spec in specs])


def causal_norm(residual: np.ndarray, window: int) -> np.ndarray:
    """E(k) = sqrt(sum_{i=k-window}^{k} e(i)^2) along the last axis, over the samples seen so far (6.2, causal)."""
    squares = np.cumsum(np.nan_to_num(residual) ** 2, axis=-1)
    shifted = np.concatenate([np.zeros(residual.shape[:-1] + (window + 1,)), squares[..., : -window - 1]], axis=-1)
    return np.sqrt(np.maximum(squares - shifted[..., : squares.shape[-1]], 0.0))


def realigned_norm(z: np.ndarray, estimate: np.ndarray, lags: tuple[int, int], window: int) -> np.ndarray:
    """Per sample, the smallest over lags low..high (samples) of the causal norm of ``z`` against ``estimate``
    delayed by the lag (its start held at its first value, as :func:`~.transmissibility.shift`)."""
    low, high = lags
    return np.min([causal_norm(z - shift(estimate, lag), window) for lag in range(low, high + 1)], axis=0)


@dataclass(frozen=True)
class NoviceParams:
    """The novice's shape: ``history`` input samples and ``older`` ones every ``older_step`` before those,
    ``hidden`` layer widths, residual ``window``, and whether each network has a linear path beside its layers
    (:class:`~qbot_lab.diagnosis.novice.networks.EnsembleMLP`)."""

    history: int = 40
    hidden: tuple[int, ...] = (128,) * 6
    window: int = 100
    linear: bool = False
    older: int = 0
    older_step: int = 10

    @property
    def ages(self) -> np.ndarray:
        """The input samples' ages (samples before the present), oldest first."""
        last = self.history - 1
        return np.concatenate([last + self.older_step * np.arange(self.older, 0, -1), np.arange(last, -1, -1)])


class Novice:
    """An ensemble of causal networks (one per expert operator) and the online decision rule.

    Parameters
    ----------
    specs : list of OperatorSpec
        What each network imitates (see :func:`operator_specs`).
    classes : list of str
        The fault classes, in the expert's order.
    params : NoviceParams
        History, layer widths and residual window.
    """

    #: The decision on the whole residual pattern (:mod:`qbot_lab.diagnosis.pattern`), where the model folder holds
    #: one; None: the lowest norm decides.
    pattern_ = None

    def __init__(self, specs: Sequence[OperatorSpec], classes: Sequence[str], params: NoviceParams = NoviceParams()):
        from qbot_lab.diagnosis.novice.networks import EnsembleMLP

        self.specs, self.classes_, self.params = list(specs), list(classes), params
        width = {len(spec.inputs) for spec in self.specs}
        if len(width) != 1:
            raise QbotLabError("every operator must have the same number of inputs")
        self.net = EnsembleMLP(len(self.specs), width.pop() * len(params.ages), params.hidden, linear=params.linear)
        self.detector_levels_: list[float] = []
        self.lag_weight_ = 1.0

    @property
    def weights(self) -> np.ndarray:
        """Each network's weight in its hypothesis' norm (the lag's price included), shape (networks,)."""
        return np.array([s.weight * (self.lag_weight_ if s.priced else 1.0) for s in self.specs])

    @property
    def hypotheses(self) -> list[Site]:
        """The class hypotheses, in order."""
        return list(dict.fromkeys(s.site for s in self.specs if s.label != "healthy"))

    @property
    def detectors(self) -> list[Site]:
        """The healthy (localisation) operators' sites, in order."""
        return list(dict.fromkeys(s.site for s in self.specs if s.label == "healthy"))

    @property
    def detector_targets(self) -> list[int]:
        """The robot each detector watches, in :attr:`detectors` order."""
        return [d.target for d in self.detectors]

    @property
    def parameter_count(self) -> int:
        """The networks' weights and biases, scaling included (the model's size)."""
        return sum(int(t.numel()) for t in self.net.state_dict().values())

    def estimates(self, run: Run, networks: Sequence[int] | None = None) -> np.ndarray:
        """Every network's causal estimate over the run, shape (networks, N); or only those of ``networks``
        (indices into :attr:`specs`)."""
        check_runs([run], need=1)
        specs = self.specs if networks is None else [self.specs[i] for i in networks]
        return self.net.predict(causal_windows(run, specs, self.params.ages), networks=networks)

    def group_norms(self, run: Run, estimates: np.ndarray | None = None,
                    networks: Sequence[int] | None = None) -> dict[Site, np.ndarray]:
        """Causal residual norm per hypothesis and detector over time (weights as the expert's), from every
        network or from ``networks`` alone (then only their groups are in it)."""
        estimates = self.estimates(run, networks) if estimates is None else estimates
        specs = self.specs if networks is None else [self.specs[i] for i in networks]
        weights = self.weights if networks is None else self.weights[list(networks)]
        norms: dict[str, np.ndarray] = {}
        for spec, weight, estimate in zip(specs, weights, estimates):
            z = signal(run, spec.output)
            norm = weight * (causal_norm(z - estimate, self.params.window) if spec.lags is None
                             else realigned_norm(z, estimate, spec.lags, self.params.window))
            norms[spec.site] = norms.get(spec.site, 0.0) + norm
        return norms

    def calibrate(self, runs: Sequence[Run], most: int = 300) -> None:
        """Learn each detector's healthy level: its median mean norm on runs where its robot is healthy
        (at most ``most`` of them, evenly spread: a median needs no more); a novice with priced networks
        then sets its lag's price on the same runs (:meth:`_price_lag`)."""
        runs = list(runs)
        runs = runs[:: max(1, len(runs) // most)]
        priced = any(spec.priced for spec in self.specs)
        detecting = None if priced else [i for i, spec in enumerate(self.specs) if spec.label == "healthy"]
        self.lag_weight_ = 1.0
        norms = [self.group_norms(run, networks=detecting) for run in runs]
        levels = []
        for detector, target in zip(self.detectors, self.detector_targets):
            levels.append(float(np.median([np.mean(n[detector]) for n, run in zip(norms, runs)
                                           if fault_target(run) != target])))
        self.detector_levels_ = levels
        if priced:
            self._price_lag(runs, norms)

    def _price_lag(self, runs: Sequence[Run], norms: Sequence[dict[Site, np.ndarray]]) -> None:
        """The lag's price as the expert's is chosen (:func:`~qbot_lab.diagnosis.expert.fitting.fit_experts`): of
        :data:`~qbot_lab.diagnosis.expert.classifier.LAG_WEIGHTS`, the one with the most ``runs`` right, then the
        largest worst margin; ``norms`` are their group norms at price 1."""
        from qbot_lab.diagnosis.expert.selection import margin

        sites = {spec.site for spec in self.specs if spec.priced}
        best = None
        for price in LAG_WEIGHTS:
            right, worst = 0, np.inf
            for run, n in zip(runs, norms):
                scores = self._run_scores(run, {site: norm * price if site in sites else norm
                                                for site, norm in n.items()})
                truth = self.classes_.index(run.label)
                right += int(np.argmin(scores) == truth)
                worst = min(worst, margin(scores, truth))
            if best is None or (right, worst) > best[:2]:
                best = (right, worst, price)
        self.lag_weight_ = float(best[2])

    @property
    def gates(self) -> dict[Site, int]:
        """The gated hypotheses (those reading held speeds) and their gates in samples."""
        return {s.site: s.hold_gate for s in self.specs if s.hold_gate is not None}

    @property
    def on_time(self) -> list[Site]:
        """The hypotheses closed where their receiver's link delivers late."""
        return list(dict.fromkeys(s.site for s in self.specs if s.on_time))

    def _gated(self, run: Run, norms: dict[Site, np.ndarray], per_sample: bool) -> dict[Site, np.ndarray]:
        """``norms`` with each gated hypothesis' norm infinite where it is closed (as
        :meth:`~qbot_lab.diagnosis.expert.classifier.Hypothesis.open`): per sample, or over the run."""
        norms = dict(norms)
        for site, gate in self.gates.items():
            opened = hold_open(run.msg_seq, site.target, gate, self.params.window)
            norms[site] = np.where(opened if per_sample else opened.any(), norms[site], np.inf)
        on_time = self.on_time
        late = late_links(run.msg_seq, self.params.window) if on_time else None
        for site in on_time:
            punctual = ~late[site.target - 2]
            norms[site] = np.where(punctual if per_sample else punctual.all(), norms[site], np.inf)
        return norms

    def _located_class_norms(self, norms: dict[Site, np.ndarray], per_sample: bool) -> np.ndarray:
        """Class norms at the located robot, (classes, N); located per sample or once per run."""
        anomaly = np.stack([norms[d] / level for d, level in zip(self.detectors, self.detector_levels_)])
        targets = self.detector_targets
        at = np.argmax(anomaly, axis=0) if per_sample else np.full(anomaly.shape[1], np.argmax(anomaly.mean(axis=1)))
        rows = []
        impossible = np.full(anomaly.shape[1], np.inf)  # a class whose faults never enter that robot
        for label in self.classes_:
            per_target = np.stack([norms.get(Site(label, t), impossible) for t in targets])
            rows.append(np.take_along_axis(per_target, at[None], axis=0)[0])
        return np.stack(rows)

    def class_norms(self, run: Run, per_sample: bool = True,
                    norms: dict[Site, np.ndarray] | None = None) -> np.ndarray:
        """Per class, the causal residual norm at the located robot, shape (classes, N) (from the run's
        :meth:`group_norms` ``norms`` where given)."""
        norms = self.group_norms(run) if norms is None else norms
        return self._located_class_norms(self._gated(run, norms, per_sample), per_sample)

    def site_decisions(self, run: Run, norms: dict[Site, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per sample, the decided class (index into :attr:`classes_`) and the robot it is located at, from the
        past alone."""
        norms = self._gated(run, self.group_norms(run) if norms is None else norms, per_sample=True)
        anomaly = np.stack([norms[d] / level for d, level in zip(self.detectors, self.detector_levels_)])
        robots = np.asarray(self.detector_targets)[np.argmax(anomaly, axis=0)]
        return pick(self.pattern_, self._located_class_norms(norms, per_sample=True), anomaly), robots

    def decisions(self, run: Run, norms: dict[Site, np.ndarray] | None = None) -> np.ndarray:
        """The online decision at every sample (index into :attr:`classes_`), from the past alone (from the
        run's :meth:`group_norms` ``norms`` where given)."""
        return self.site_decisions(run, norms)[0]

    def run_scores(self, run: Run, norms: dict[Site, np.ndarray] | None = None, since: int = 0) -> np.ndarray:
        """Per class, the mean norm over the run (located once per run): the per-run decision's basis (from
        the run's :meth:`group_norms` ``norms`` where given); with ``since``, over the run from that sample on
        (located there, the norms of the windows that begin there or later)."""
        return self._run_scores(run, self.group_norms(run) if norms is None else norms, since)

    def locate(self, run: Run, norms: dict[Site, np.ndarray] | None = None) -> int | None:
        """The robot the per-run decision is located at: the detector's whose mean norm over the run, relative
        to its healthy level, is largest (None without detectors)."""
        if not self.detectors:
            return None
        norms = self.group_norms(run) if norms is None else norms
        anomaly = [np.mean(norms[d]) / level for d, level in zip(self.detectors, self.detector_levels_)]
        return self.detector_targets[int(np.argmax(anomaly))]

    def verdict(self, run: Run) -> tuple[np.ndarray, int | None]:
        """The per-run decision's basis (:meth:`run_scores`) and its robot (:meth:`locate`), the networks run
        once for both."""
        evidence = self.evidence(run)
        return evidence.scores, evidence.located

    def evidence(self, run: Run, norms: dict[Site, np.ndarray] | None = None, since: int = 0) -> Evidence:
        """What the per-run decision reads (:mod:`qbot_lab.diagnosis.pattern`), from sample ``since`` on: the mean
        class norms at the located robot, every robot's mean healthy norm (of the causal windows that end from
        ``since + window`` on) relative to its level, and the robot :meth:`locate` names (the networks run once)."""
        norms = self.group_norms(run) if norms is None else norms
        first = since + self.params.window
        healthy = np.array([norms[d][first:].mean() / level for d, level in zip(self.detectors, self.detector_levels_)])
        return Evidence(self._run_scores(run, norms, since), healthy, self.locate(run, norms))

    def _run_scores(self, run: Run, norms: dict[Site, np.ndarray], since: int = 0) -> np.ndarray:
        gated = self._gated(run, norms, per_sample=False)
        located = self._located_class_norms({site: norm[since:] for site, norm in gated.items()}, per_sample=False)
        return located[:, self.params.window :].mean(axis=1)

    def predict(self, runs: Sequence[Run]) -> list[str]:
        """Per-run decisions: the class with the lowest mean norm, or the pattern decision's
        (:mod:`qbot_lab.diagnosis.pattern`)."""
        return [label_of(self, self.evidence(run)) for run in runs]

    # ---- checkpoints: state_dict + JSON, never a pickle --------------------------------------------------

    def fit(self, x: np.ndarray, y: np.ndarray, *, epochs: int, batch: int = 512, lr: float = 1e-3, seed: int = 0,
            progress: Callable[[int, float], None] | None = None) -> Novice:
        """Learn the networks' input and output scaling from samples ``x`` (networks, samples, inputs) and the
        expert's targets ``y`` (networks, samples), then train on them for ``epochs`` passes (D0); the losses per
        pass are kept in ``losses_``. Calibrate (:meth:`calibrate`) before deciding."""
        self.net.set_scaling(x, y)
        return self.partial_fit(x, y, epochs=epochs, batch=batch, lr=lr, seed=seed, progress=progress)

    def partial_fit(self, x: np.ndarray, y: np.ndarray, *, epochs: int, batch: int = 512, lr: float = 1e-3,
                    seed: int = 0, progress: Callable[[int, float], None] | None = None) -> Novice:
        """Go on training on ``x``, ``y`` with the scaling kept (a DAgger retraining); losses in ``losses_``."""
        self.losses_ = self.net.fit(x, y, epochs=epochs, batch=batch, lr=lr, seed=seed, progress=progress)
        return self

    def save(self, folder: Path, name: str = "dagger", extra: dict[str, Any] | None = None) -> None:
        """Write ``<name>.pt`` (the networks' state_dict) and ``<name>.json`` (everything else), atomically."""
        import io

        import torch

        folder = Path(folder)
        buffer = io.BytesIO()
        torch.save(self.net.state_dict(), buffer)
        meta = {"kind": "qbot_lab.novice", "schema_version": 1, "classes": self.classes_,
                "params": asdict(self.params), "specs": [asdict(s) for s in self.specs],
                "detector_levels": self.detector_levels_, "lag_weight": self.lag_weight_, **(extra or {})}
        write_bytes(folder / f"{name}.pt", buffer.getvalue())
        write_bytes(folder / f"{name}.json", json.dumps(meta, indent=1).encode())

    @classmethod
    def load(cls, folder: Path, name: str = "dagger") -> Novice:
        """Read a checkpoint written by :meth:`save` (``weights_only=True``); its JSON is kept in ``checkpoint_``.
        ``dagger`` reads ``novice`` in a model folder written before the DAgger novice had one name."""
        import torch

        folder = Path(folder)
        if name in LEGACY_CHECKPOINTS and not (folder / f"{name}.json").exists() \
                and (folder / f"{LEGACY_CHECKPOINTS[name]}.json").exists():
            name = LEGACY_CHECKPOINTS[name]
        meta_path, weights_path = folder / f"{name}.json", folder / f"{name}.pt"
        for path in (meta_path, weights_path):
            if not path.is_file():
                raise CheckpointError(f"checkpoint file {path} is missing")
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
            if meta.get("kind") != "qbot_lab.novice" or meta.get("schema_version") != 1:
                raise CheckpointError(f"{meta_path} is not a qbot_lab novice checkpoint")
            params = meta["params"]
            novice = cls([OperatorSpec(**{**s, "inputs": tuple(s["inputs"]),
                                          "lags": None if s.get("lags") is None else tuple(s["lags"])})
                          for s in meta["specs"]],
                         meta["classes"], NoviceParams(params["history"], tuple(params["hidden"]), params["window"],
                                                       bool(params.get("linear", False)), int(params.get("older", 0)),
                                                       int(params.get("older_step", 10))))
            novice.detector_levels_ = [float(x) for x in meta["detector_levels"]]
            novice.lag_weight_ = float(meta.get("lag_weight", 1.0))
        except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"{meta_path} is corrupt: {exc}") from None
        try:
            state = torch.load(weights_path, map_location="cpu", weights_only=True)
            novice.net.load_state_dict(state)
        except Exception as exc:  # torch raises many kinds for a bad file: all mean the same to a user
            raise CheckpointError(f"{weights_path} is corrupt or does not fit {meta_path}: "
                                  f"{' '.join(str(exc).split())[:200]}") from None
        novice.checkpoint_ = meta
        return novice
