"""DAgger (paper Algorithm 1): the novice learns from D0, then from the expert's labels wherever it disagrees.

Each epoch runs ``rollouts`` fresh simulated runs from the testbed with the novice in charge; at every sample
where the novice's online decision differs from the expert's, the expert's labels (every operator's estimate)
are recorded; the aggregate D grows and the novice is retrained at the end of the epoch. The novice's decision
at sample k uses the window of samples k - w .. k; it is compared with the expert's decision on that same
window. The decisions do not act on the platoon here, so DAgger is supervised learning on aggregated
disagreements (see DESIGN.md); a mixing schedule ``beta`` (the chance that the expert labels a sample whatever
the agreement) is kept for users who close the loop.

A training folder holds ``expert.json``, ``novice_d0.{pt,json}``, ``round-NNN.{pt,json}`` per epoch,
``novice.{pt,json}`` (the final DAgger novice), ``aggregate-NNN.json`` (which rollout samples each epoch added),
``log.json`` and ``dagger.png``. An interrupted training resumes from its last finished epoch.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .config import ExperimentConfig, from_mapping, read_toml, to_mapping
from .dataset import run_seed
from .errors import QbotLabError
from .evaluation import score
from .expert import TransmissibilityExpert
from .novice import Novice, NoviceParams, causal_windows, expert_targets, operator_specs
from .offline import fit_experts
from .platforms import platform_of, simulator
from .runs import Run, write_bytes

__all__ = ["TrainingConfig", "load_training_config", "BetaSchedule", "train", "add_class"]


@dataclass(frozen=True)
class TrainingConfig:
    """How the novice is trained (``training/quick.toml``, ``training/paper.toml``).

    The experts' FIR orders are chosen by validation on D0 (as ``qbot-lab expert`` does), not set here.

    Parameters
    ----------
    history : int
        Samples of past and present input the networks see (4 s covers the longest delay).
    hidden : tuple of int
        Hidden layer widths of every network (paper: six of 128).
    window : int
        Residual-norm window w in samples (paper: 100).
    stride : int
        Use every ``stride``-th sample of D0 (neighbouring samples say nearly the same).
    d0_epochs : int
        Passes over D0 before DAgger.
    dagger_epochs : int
        K_e, DAgger epochs (paper: 40).
    rollouts : int
        K_r, fresh simulated runs per epoch (paper: 100).
    retrain_epochs : int
        Passes over the aggregate D at the end of each DAgger epoch.
    validation_per_class : int
        Fresh simulated runs per class scored after every epoch.
    batch, lr : int, float
        Minibatch size and Adam learning rate.
    beta : float
        Initial chance that the expert labels a sample regardless of agreement; decays as beta * decay^epoch.
    beta_decay : float
        Its decay per epoch.
    seed : int
        Seed of the weights, the shuffles and the rollouts' runs.
    """

    history: int = 40
    hidden: tuple[int, ...] = (128, 128, 128, 128, 128, 128)
    window: int = 100
    stride: int = 3
    d0_epochs: int = 4
    dagger_epochs: int = 4
    rollouts: int = 30
    retrain_epochs: int = 2
    validation_per_class: int = 10
    batch: int = 256
    lr: float = 1e-3
    beta: float = 0.0
    beta_decay: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("history", "window", "stride", "d0_epochs", "batch", "validation_per_class"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise QbotLabError(f"training.{name} must be a positive whole number, got {value!r}")
        for name in ("dagger_epochs", "rollouts", "retrain_epochs", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise QbotLabError(f"training.{name} must be a whole number >= 0, got {value!r}")
        if not (0.0 <= self.beta <= 1.0 and 0.0 <= self.beta_decay <= 1.0) or not 0 < self.lr < 1:
            raise QbotLabError("training.beta and beta_decay must lie in [0, 1], lr in (0, 1)")


def load_training_config(path: Path | None) -> TrainingConfig:
    """The training configuration from a TOML file (table ``[training]``), or the defaults."""
    if path is None:
        return TrainingConfig()
    values = read_toml(path)
    unknown = set(values) - {"training"}
    if unknown:
        raise QbotLabError(f"unknown table(s) {sorted(unknown)} in {path}; expected [training]")
    return from_mapping(values.get("training", {}), TrainingConfig, "training.")


class BetaSchedule:
    """beta_i = beta * decay^i: the chance, in epoch i, that the expert labels a sample whatever the agreement."""

    def __init__(self, beta: float, decay: float):
        self.beta, self.decay = beta, decay

    def __call__(self, epoch: int) -> float:
        return self.beta * self.decay**epoch


def _samples(runs: Sequence[Run], expert: TransmissibilityExpert, novice: Novice,
             masks: Sequence[np.ndarray] | None = None, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Network inputs and expert targets of the chosen samples of runs (every ``stride``-th, or by mask)."""
    xs, ys = [], []
    for i, run in enumerate(runs):
        x = causal_windows(run, novice.specs, novice.params.history)
        y = expert_targets(expert, run)
        pick = masks[i] if masks is not None else np.arange(run.samples) % stride == 0
        xs.append(x[:, pick].astype(np.float32))  # float32: the networks' precision, half the memory
        ys.append(y[:, pick])
    return np.concatenate(xs, axis=1), np.concatenate(ys, axis=1)


def disagreement(expert: TransmissibilityExpert, novice: Novice, run: Run) -> tuple[np.ndarray, np.ndarray]:
    """Samples where both decide, and where they differ: the novice at k against the expert on window k-w..k."""
    w = novice.params.window
    ours = novice.decisions(run)
    theirs = np.full(run.samples, -1)
    theirs[w:] = expert.decisions(run)[:-w]
    decided = (theirs >= 0) & (np.arange(run.samples) >= w)
    return decided, decided & (ours != theirs)


class _Log:
    """The per-epoch training log, rewritten atomically after every epoch."""

    def __init__(self, path: Path):
        self.path = path
        self.entries: list[dict[str, Any]] = json.loads(path.read_text())["epochs"] if path.exists() else []

    def add(self, entry: dict[str, Any], header: dict[str, Any]) -> None:
        self.entries = [e for e in self.entries if e["epoch"] < entry["epoch"]] + [entry]
        write_bytes(self.path, json.dumps({**header, "epochs": self.entries}, indent=1).encode())


def _rollouts(config: ExperimentConfig, classes: Sequence[str], count: int, seed: int, epoch: int) -> list[Run]:
    """``count`` fresh runs for DAgger epoch ``epoch`` (classes in turn; seeds never shared with a dataset's)."""
    simulate = simulator(platform_of(config), threads=2)
    runs = []
    for c, label in enumerate(classes):
        seeds = [run_seed(seed, 1000 + epoch, i) for i in range(c, count, len(classes))]
        if seeds:
            runs += simulate(config.replace(fault={"name": label}), seeds)
    return runs


def _validate(expert, novice, runs) -> dict[str, Any]:
    truth = [run.label for run in runs]
    result = score(truth, novice.predict(runs), novice.classes_)
    agree = []
    for run in runs:
        decided, differ = disagreement(expert, novice, run)
        agree.append(1.0 - differ.sum() / max(decided.sum(), 1))
    return {"accuracy": result["accuracy"], "per_class": result["per_class"],
            "sample_agreement": float(np.mean(agree))}


def train(d0: Sequence[Run], config: ExperimentConfig, out: Path, settings: TrainingConfig = TrainingConfig(),
          progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Train the novice on D0 and improve it with DAgger; resumable. Returns the log."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda text: None)
    classes = list(dict.fromkeys(run.label for run in d0))
    started = time.perf_counter()
    say("choosing the experts' FIR orders by validation on D0")
    fitted = fit_experts(d0, classes, settings.window, np.random.default_rng([settings.seed, 3]))
    expert, paper = fitted["experts"]["transmissibility_extended"], fitted["experts"]["transmissibility"]
    header = {"settings": asdict(settings), "classes": classes, "d0_runs": len(d0), "expert_orders": fitted["orders"]}
    write_bytes(out / "expert.json", json.dumps({"extended": expert.to_json(), "paper": paper.to_json(),
                                                 "experiment": to_mapping(config),
                                                 "platform": platform_of(config)}).encode())
    log = _Log(out / "log.json")
    params = NoviceParams(settings.history, tuple(settings.hidden), settings.window)
    validation = _rollouts(config, classes, settings.validation_per_class * len(classes), settings.seed, 999)
    done = [e["epoch"] for e in log.entries]
    novice = Novice(operator_specs(expert), classes, params)
    x0, y0 = _samples(d0, expert, novice, stride=settings.stride)
    xa, ya = x0[:, :0], y0[:, :0]
    resuming = 0 in done and (out / "novice_d0.pt").exists()
    updates = 0
    if resuming:
        last = max(done)
        novice, _ = Novice.load(out, f"round-{last:03d}" if last > 0 else "novice_d0")
        for previous in range(1, last + 1):  # the aggregate so far, from its recorded rollout samples
            xp, yp = _aggregate(out, previous, config, expert, novice)
            xa, ya = np.concatenate([xa, xp], axis=1), np.concatenate([ya, yp], axis=1)
        say(f"resuming after epoch {last}")
    else:
        x, y = x0, y0
        novice.net.set_scaling(x, y)
        t0 = time.perf_counter()
        losses = novice.net.fit(x, y, epochs=settings.d0_epochs, batch=settings.batch, lr=settings.lr,
                                seed=settings.seed, progress=lambda e, loss: say(f"D0 pass {e + 1}: loss {loss:.4f}"))
        updates += len(novice.specs) * x.shape[1] * settings.d0_epochs
        novice.calibrate(d0)
        novice.save(out, "novice_d0")
        log.add({"epoch": 0, "loss": losses[-1], "samples_aggregated": 0, "aggregate_size": int(x.shape[1]),
                 "disagreement_rate": None, "train_s": time.perf_counter() - t0,
                 "validation": _validate(expert, novice, validation)}, header)
        last = 0
    updates += _dagger_epochs(out, d0, config, classes, expert, novice, x0, y0, xa, ya, last, settings, validation,
                              log, header, say)
    novice.save(out, "novice", extra={"epochs": settings.dagger_epochs})
    _plot(log.entries, out / "dagger.png")
    wall = time.perf_counter() - started
    say(f"trained in {wall:.0f} s")
    return {**header, "epochs": log.entries, "wall_s": wall, "network_sample_updates": updates}


def _dagger_epochs(out, d0, config, classes, expert, novice, x0, y0, xa, ya, last, settings, validation, log, header,
                   say) -> int:
    """DAgger epochs ``last + 1 .. settings.dagger_epochs`` (Algorithm 1's outer loop); returns the
    network-sample updates spent (networks x samples x passes)."""
    updates = 0
    beta = BetaSchedule(settings.beta, settings.beta_decay)
    rng = np.random.default_rng([settings.seed, 7])
    for epoch in range(last + 1, settings.dagger_epochs + 1):
        t0 = time.perf_counter()
        rollouts = _rollouts(config, classes, settings.rollouts, settings.seed, epoch)
        masks, decided, differ = [], 0, 0
        for run in rollouts:
            both, wrong = disagreement(expert, novice, run)
            take = wrong | (both & (rng.random(run.samples) < beta(epoch - 1)))
            masks.append(take)
            decided, differ = decided + int(both.sum()), differ + int(wrong.sum())
        write_bytes(out / f"aggregate-{epoch:03d}.json", json.dumps(
            [{"seed": r.meta["seed"], "label": r.label, "samples": np.flatnonzero(m).tolist()}
             for r, m in zip(rollouts, masks)]).encode())
        xn, yn = _samples(rollouts, expert, novice, masks=masks)
        xa, ya = np.concatenate([xa, xn], axis=1), np.concatenate([ya, yn], axis=1)
        x, y = np.concatenate([x0, xa], axis=1), np.concatenate([y0, ya], axis=1)
        losses = novice.net.fit(x, y, epochs=settings.retrain_epochs, batch=settings.batch, lr=settings.lr,
                                seed=settings.seed + epoch)
        updates += len(novice.specs) * x.shape[1] * settings.retrain_epochs
        novice.calibrate(d0)
        novice.save(out, f"round-{epoch:03d}")
        entry = {"epoch": epoch, "loss": losses[-1] if losses else None, "samples_aggregated": int(xn.shape[1]),
                 "aggregate_size": int(x.shape[1]), "disagreement_rate": differ / max(decided, 1),
                 "beta": beta(epoch - 1), "train_s": time.perf_counter() - t0,
                 "validation": _validate(expert, novice, validation)}
        log.add(entry, header)
        say(f"DAgger epoch {epoch}/{settings.dagger_epochs}: disagreement {100 * entry['disagreement_rate']:.1f} %, "
            f"+{entry['samples_aggregated']} samples, validation {100 * entry['validation']['accuracy']:.1f} %")
    return updates


def add_class(model: Path, new: Sequence[Run], old: Sequence[Run], config: ExperimentConfig, out: Path,
              settings: TrainingConfig = TrainingConfig(), progress: Callable[[str], None] | None = None
              ) -> dict[str, Any]:
    """Add a fault class to a trained model without retraining it from scratch (paper Section 6).

    1. Identify the new class's transmissibility operators on its runs ``new`` (seconds: least squares).
    2. Give the novice networks for the new operators, trained on ``new`` plus a sample ``old`` of the trained
       classes' runs (so they also learn what the new class's estimate looks like under other faults); the
       trained networks keep their weights.
    3. Continue DAgger for ``settings.dagger_epochs`` epochs with rollouts of every class, aggregating the expert's
       labels where the novice disagrees, and retrain every network on that aggregate and the new class's data.

    Returns a log with the compute spent (wall time, network-sample updates) for comparison with :func:`train`.
    """
    from .expert import Hypothesis, _robot_operators
    from .networks import EnsembleMLP

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda text: None)
    started = time.perf_counter()
    from .models import read_expert_file

    model = Path(model)
    saved = read_expert_file(model)
    expert = TransmissibilityExpert.from_json(saved["extended"])
    paper = TransmissibilityExpert.from_json(saved["paper"])
    trained, _ = Novice.load(model, "novice")
    label = new[0].label
    if any(run.label != label for run in new) or label in trained.classes_:
        raise QbotLabError(f"give runs of one new class; the model already knows {', '.join(trained.classes_)}")
    template = expert.hypotheses[0].operators[0]
    added = [Hypothesis(label, target, _robot_operators(target, template.d, template.r, template.ridge, False, True,
                                                        template.max_lag), expert.hypotheses[0].weights)
             for target in sorted({h.target for h in expert.hypotheses})]
    for hypothesis in added:
        hypothesis.fit([run for run in new if hypothesis.matches(run)])
    expert.hypotheses += added
    paper_new = Hypothesis(label, None, [operator_from_paper(paper)])
    paper_new.fit(new)
    paper.hypotheses.append(paper_new)
    classes = [*trained.classes_, label]
    novice = Novice(operator_specs(expert), classes, trained.params)
    index = {(s.group, s.output): i for i, s in enumerate(novice.specs)}
    old_pairs = [(index[(s.group, s.output)], i) for i, s in enumerate(trained.specs)]
    new_ids = [i for i, s in enumerate(novice.specs) if s.label == label]
    novice.net.copy_networks(trained.net, old_pairs)
    expert_json = {"extended": expert.to_json(), "paper": paper.to_json(), "experiment": saved["experiment"],
                   "platform": saved.get("platform", "qbot")}
    write_bytes(out / "expert.json", json.dumps(expert_json).encode())
    say(f"fitted the {label} operators in {time.perf_counter() - started:.1f} s")

    # New networks alone: a small ensemble trained on new-class and old-class runs, then merged.
    x_all, y_all = _samples([*new, *old], expert, novice, stride=settings.stride)
    small = EnsembleMLP(len(new_ids), x_all.shape[2], trained.params.hidden, seed=settings.seed + 11)
    small.set_scaling(x_all[new_ids], y_all[new_ids])
    small.fit(x_all[new_ids], y_all[new_ids], epochs=settings.d0_epochs, batch=settings.batch, lr=settings.lr,
              seed=settings.seed + 11)
    updates = len(new_ids) * x_all.shape[1] * settings.d0_epochs
    novice.net.copy_networks(small, list(zip(new_ids, range(len(new_ids)))))
    runs = [*new, *old]
    novice.calibrate(runs)
    novice.save(out, "novice_d0")
    log = _Log(out / "log.json")
    header = {"settings": asdict(settings), "classes": classes, "added_class": label, "from_model": str(model),
              "d0_runs": len(runs)}
    validation = _rollouts(config, classes, settings.validation_per_class * len(classes), settings.seed, 999)
    log.add({"epoch": 0, "samples_aggregated": 0, "aggregate_size": int(x_all.shape[1]), "disagreement_rate": None,
             "validation": _validate(expert, novice, validation)}, header)
    updates += _dagger_epochs(out, runs, config, classes, expert, novice, x_all, y_all, x_all[:, :0], y_all[:, :0], 0,
                              settings, validation, log, header, say)
    novice.save(out, "novice", extra={"epochs": settings.dagger_epochs, "added_class": label})
    _plot(log.entries, out / "dagger.png")
    wall = time.perf_counter() - started
    return {**header, "epochs": log.entries, "wall_s": wall, "network_sample_updates": updates}


def operator_from_paper(paper: TransmissibilityExpert):
    """A fresh, unfitted copy of the paper expert's operator (same orders)."""
    from .transmissibility import FIRTransmissibility

    op = paper.hypotheses[0].operators[0]
    return FIRTransmissibility(op.output, op.inputs, d=op.d, r=op.r, ridge=op.ridge)


def _aggregate(out: Path, epoch: int, config: ExperimentConfig, expert, novice) -> tuple[np.ndarray, np.ndarray]:
    """Re-create the samples epoch ``epoch`` aggregated (its rollouts are re-simulated from their seeds)."""
    simulate = simulator(platform_of(config), threads=2)
    records = json.loads((out / f"aggregate-{epoch:03d}.json").read_text())
    runs, masks = [], []
    for label in dict.fromkeys(r["label"] for r in records):
        group = [r for r in records if r["label"] == label]
        runs += simulate(config.replace(fault={"name": label}), [r["seed"] for r in group])
        for r, run in zip(group, runs[-len(group):]):
            mask = np.zeros(run.samples, dtype=bool)
            mask[r["samples"]] = True
            masks.append(mask)
    return _samples(runs, expert, novice, masks=masks)


def _plot(entries: list[dict], path: Path) -> None:
    from .figures import pyplot, save_png

    plt = pyplot()
    epochs = [e["epoch"] for e in entries]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    a.plot(epochs[1:], [100 * e["disagreement_rate"] for e in entries[1:]], "o-", label="rollout disagreement")
    a.plot(epochs, [100 * (1 - e["validation"]["sample_agreement"]) for e in entries], "s--",
           label="validation disagreement")
    a.set(xlabel="DAgger epoch", ylabel="% of samples", title="novice vs expert, per sample")
    a.legend()
    b.plot(epochs, [100 * e["validation"]["accuracy"] for e in entries], "o-")
    b.set(xlabel="DAgger epoch", ylabel="% runs correct", title="validation accuracy (per run)")
    fig.tight_layout()
    save_png(fig, path)
