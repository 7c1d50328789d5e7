"""DAgger (paper Algorithm 1): the novice learns from D0, then from the expert's labels wherever it disagrees.

Each epoch runs ``rollouts`` fresh simulated runs with the novice in charge; at every sample where the novice's
online decision differs from the expert's, the expert's labels (every operator's estimate) are recorded; the
aggregate D grows and the novice is retrained at the end of the epoch. The novice's decision at sample k uses
the window of samples k - w .. k; it is compared with the expert's decision on that same window. By default
the decisions do not act on the platoon, so DAgger is supervised learning on aggregated disagreements; with
``training.in_the_loop`` the novice's held decisions drive each rollout's platoon through the mitigation
policies, so its mistakes change the states it then sees (DAgger's own case). A mixing schedule ``beta`` (the
chance that the expert labels a sample whatever the agreement) is kept.

The model folder's format is :mod:`qbot_lab.diagnosis.models`'s; an interrupted training resumes from its last
finished epoch, with the experts its D0 stage saved.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qbot_lab.config import to_mapping
from qbot_lab.data.platforms import platform_of
from qbot_lab.diagnosis.expert.classifier import TransmissibilityExpert
from qbot_lab.diagnosis.expert.fitting import fit_experts
from qbot_lab.diagnosis.models import TrainingLog, read_expert_file, write_expert_file
from qbot_lab.diagnosis.novice.causal import Novice, NoviceParams, operator_specs
from qbot_lab.diagnosis.scoring import decide, score
from qbot_lab.diagnosis.training.rollouts import (disagreement, expert_decisions, record_aggregate,
                                                  replay_aggregate, rollouts, training_samples)
from qbot_lab.diagnosis.training.config import (YAW_SIGNALS, BetaSchedule, Stopwatch, TrainingConfig,
                                                resume_conflicts, rollout_config)
from qbot_lab.errors import ConfigError, QbotLabError
from qbot_lab.runs import Run, write_bytes

if TYPE_CHECKING:
    from qbot_lab.diagnosis.models import Model

__all__ = ["DaggerTrainer", "train", "start_from", "DaggerRun", "DaggerRounds", "dagger_epochs", "save_final_novice",
           "final_rounds", "averaged_novice", "ValidationRuns", "plot_log"]


class ValidationRuns:
    """Fresh runs the novice is scored on after every epoch, with the expert's per-sample decisions on them
    (:func:`~qbot_lab.diagnosis.training.rollouts.expert_decisions`, ``window``: the novice's), computed once: the
    expert does not change over a training."""

    def __init__(self, expert: TransmissibilityExpert, runs: Sequence[Run], window: int):
        self.expert, self.runs = expert, list(runs)
        self.expert_decisions = [expert_decisions(expert, run, window) for run in self.runs]

    def score(self, novice: Novice) -> dict[str, Any]:
        """The novice's per-run accuracy and its per-sample agreement with the expert (the networks run once per
        run for both)."""
        truth = [run.label for run in self.runs]
        predicted, agree = [], []
        for run, theirs in zip(self.runs, self.expert_decisions):
            norms = novice.group_norms(run)
            predicted.append(decide(novice.run_scores(run, norms), novice.classes_))
            decided, differ = disagreement(self.expert, novice, run, norms, theirs)
            agree.append(1.0 - differ.sum() / max(decided.sum(), 1))
        result = score(truth, predicted, novice.classes_)
        return {"accuracy": result["accuracy"], "per_class": result["per_class"],
                "sample_agreement": float(np.mean(agree))}


@dataclass
class DaggerRun:
    """Everything a DAgger loop works with: where it writes, what it imitates and the data it has so far.

    ``calibration`` runs set the novice's detector levels after each retraining; ``x0``/``y0`` are the base
    samples (D0's, or a new class's), ``xa``/``ya`` the aggregate of rollout samples; ``validation`` runs are
    scored after every epoch; ``config`` is the configuration the rollouts run in (``training.rollout_tier``),
    on ``threads`` MuJoCo threads, or on those ``epoch_threads`` returns, asked before each epoch, or by an
    entered ``executor`` (:mod:`qbot_lab.data.executors`).
    """

    out: Path
    config: Any
    classes: list[str]
    expert: TransmissibilityExpert
    novice: Novice
    calibration: Sequence[Run]
    x0: np.ndarray
    y0: np.ndarray
    xa: np.ndarray
    ya: np.ndarray
    settings: TrainingConfig
    validation: ValidationRuns
    log: TrainingLog
    header: dict[str, Any]
    say: Callable[[str], None]
    watch: Stopwatch = field(default_factory=Stopwatch)
    threads: int = 2
    epoch_threads: Callable[[], int] | None = None
    executor: Any = None


class DaggerTrainer:
    """DAgger driven round by round, as the ``imitation`` library's ``DAggerTrainer``: :meth:`start` runs the D0
    stage (or reads it back), each :meth:`extend_and_update` runs one DAgger round (rollouts with the novice, the
    expert's labels where it disagrees, retraining, ``round-NNN`` saved) and :meth:`finish` writes the final
    novice and returns the :class:`~qbot_lab.diagnosis.models.Model`. A trainer made again on the same folder
    resumes after its last saved round, with the same bits as one that was never stopped.

    The folder::

        out/
          expert.json            both experts, the D0 experiment's configuration and platform
          novice_d0.{pt,json}    the novice after D0 (round 0)
          round-NNN.{pt,json}    the novice after DAgger round NNN
          aggregate-NNN.json     the rollout samples round NNN added (a resume simulates them again)
          log.json               one entry per round: loss, disagreement, validation, timings
          dagger.{pt,json}       the final DAgger novice (finish)
          dagger.png             the rounds' progress

    ``threads``: MuJoCo threads of its simulations (validation runs, rollouts; any count gives the same model),
    or what ``epoch_threads`` returns, asked before each round; ``executor``: an entered engine of
    :mod:`qbot_lab.data.executors` (a Dask cluster, a process pool) that runs them instead, with the same bits.
    """

    def __init__(self, d0: Sequence[Run], config: Any, out: Path, settings: TrainingConfig = TrainingConfig(),
                 progress: Callable[[str], None] | None = None, threads: int = 2,
                 epoch_threads: Callable[[], int] | None = None, executor=None):
        self.d0, self.config, self.out, self.settings = list(d0), config, Path(out), settings
        self.progress, self.threads, self.epoch_threads = progress, threads, epoch_threads
        self.executor = executor
        self.params = NoviceParams(settings.history, tuple(settings.hidden), settings.window, settings.linear,
                                   settings.older, settings.older_step)
        reach, shortest = int(self.params.ages.max()) + 1, min(run.samples for run in self.d0)
        if reach > shortest:
            raise QbotLabError(f"the networks read {reach} samples back (training.history, older, older_step), more "
                               f"than D0's shortest run holds ({shortest}): their oldest inputs would be zeros in "
                               f"every sample; make longer runs (--duration) or read less far back")
        self.round_num = -1  # the last finished round: 0 after D0
        self.updates = 0  # network-sample updates spent (networks x samples x passes)

    def _say(self, text: str) -> None:
        if self.progress is not None:
            self.progress(text)

    def start(self) -> DaggerTrainer:
        """The D0 stage: the experts' orders chosen by validation on D0 and fitted, the novice trained on D0's
        samples and calibrated (``novice_d0``); or, where the folder holds it, that stage and every round after
        it read back (the aggregate rebuilt from its recorded rollout seeds). Returns the trainer."""
        out, settings, d0, config = self.out, self.settings, self.d0, self.config
        out.mkdir(parents=True, exist_ok=True)
        say = self._say
        # healthy runs (class none) may sit in D0: no class of their own, but the novice's networks learn from
        # them and its detectors' healthy levels come from them too; the experts are fitted on the faulty runs
        classes = [label for label in dict.fromkeys(run.label for run in d0) if label != "none"]
        faulty = [run for run in d0 if run.label != "none"]
        if not classes:
            raise QbotLabError("D0 holds healthy runs alone: the classifiers need runs of at least one fault class")
        self._started = time.perf_counter()
        watch = Stopwatch()
        params = self.params
        log = TrainingLog(out / "log.json")
        done = [e["epoch"] for e in log.entries]
        try:
            changed = resume_conflicts(log.header.get("settings"), settings, max(done) > 0) if done else []
        except ConfigError as exc:
            raise QbotLabError(f"{out / 'log.json'} holds no training settings this version reads ({exc}); choose "
                               "another --out") from None
        if changed:
            raise QbotLabError(f"{out} holds a training with other settings ({', '.join(changed)}); resume it with "
                               "its own, or choose another --out")
        resuming = 0 in done and (out / "novice_d0.pt").exists() and "expert_orders" in log.header
        if resuming:  # the D0 stage's experts as it saved them (fitting them again gives the same)
            saved = read_expert_file(out)
            expert, paper = (TransmissibilityExpert.from_json(saved[key]) for key in ("extended", "paper"))
            orders = log.header["expert_orders"]
        else:
            say("choosing the experts' FIR orders by validation on D0")
            with watch("expert_fit"):
                fitted = fit_experts(faulty, classes, settings.window, np.random.default_rng([settings.seed, 3]),
                                     yaw_signal=YAW_SIGNALS[settings.yaw], search_per_class=settings.search_per_class)
            expert, paper = fitted["experts"]["transmissibility_extended"], fitted["experts"]["transmissibility"]
            orders = fitted["orders"]
            write_expert_file(out, expert, paper, to_mapping(config), platform_of(config))
        header = {"settings": asdict(settings), "classes": classes, "d0_runs": len(d0), "expert_orders": orders}
        with watch("validation_runs"):
            runs = rollouts(config, classes, settings.validation_per_class * len(classes), settings.seed, 999,
                            threads=self.threads, executor=self.executor)
        with watch("validation"):
            validation = ValidationRuns(expert, runs, params.window)
        novice = Novice(operator_specs(expert), classes, params)
        with watch("d0_labelling"):
            x0, y0 = training_samples(d0, expert, novice, stride=settings.stride)
        xa, ya = x0[:, :0], y0[:, :0]
        if resuming:
            last = max(done)
            novice = Novice.load(out, f"round-{last:03d}" if last > 0 else "novice_d0")
            for previous in range(1, last + 1):  # the aggregate so far, from its recorded rollout samples
                xp, yp = replay_aggregate(out, previous, rollout_config(config, settings), expert, novice,
                                          settings.in_the_loop, self.threads, self.executor)
                xa, ya = np.concatenate([xa, xp], axis=1), np.concatenate([ya, yp], axis=1)
            say(f"resuming after epoch {last}")
        else:
            t0 = time.perf_counter()
            with watch("d0_passes"):
                novice.fit(x0, y0, epochs=settings.d0_epochs, batch=settings.batch, lr=settings.lr,
                           seed=settings.seed, progress=lambda e, loss: say(f"D0 pass {e + 1}: loss {loss:.4f}"))
            self.updates += len(novice.specs) * x0.shape[1] * settings.d0_epochs
            with watch("calibration"):
                novice.calibrate(d0)
            with watch("io"):
                novice.save(out, "novice_d0")
            with watch("validation"):
                scored = validation.score(novice)
            train_s = time.perf_counter() - t0
            parts = watch.split()
            log.add({"epoch": 0, "loss": novice.losses_[-1], "samples_aggregated": 0,
                     "aggregate_size": int(x0.shape[1]), "disagreement_rate": None, "train_s": train_s,
                     "validation": scored, "timings_s": parts}, header)
            say(f"D0: {Stopwatch.describe(parts)}")
            last = 0
        self.state = DaggerRun(out, rollout_config(config, settings), classes, expert, novice, d0, x0, y0, xa, ya,
                               settings, validation, log, header, say, watch, self.threads, self.epoch_threads,
                               self.executor)
        self._rounds = DaggerRounds(settings)
        self.round_num = last
        return self

    def extend_and_update(self) -> dict[str, Any]:
        """One DAgger round after the last; returns its log entry."""
        if self.round_num < 0:
            raise QbotLabError("start the trainer (its D0 stage) before its DAgger rounds")
        if self.round_num >= self.settings.dagger_epochs:
            raise QbotLabError(f"all {self.settings.dagger_epochs} DAgger rounds (training.dagger_epochs) are done")
        entry, updates = self._rounds.run(self.state, self.round_num + 1)
        self.updates += updates
        self.round_num += 1
        return entry

    def finish(self) -> Model:
        """Write the final DAgger novice and the progress figure; returns the model, its ``log`` the training's
        (settings, epochs, wall time, network-sample updates, where the time went)."""
        from qbot_lab.diagnosis.models import load_model
        from qbot_lab.diagnosis.training.decisions import fit_pattern_decisions

        state = self.state
        averaged = save_final_novice(state, self.round_num, {"epochs": self.round_num})
        plot_log(state.log.entries, self.out / "dagger.png")
        wall = time.perf_counter() - self._started
        breakdown: dict[str, float] = {}
        for entry in state.log.entries:
            if "copied_from" in entry:  # another training's D0 stage (start_from): not this one's time
                continue
            for part, seconds in entry.get("timings_s", {}).items():
                breakdown[part] = breakdown.get(part, 0.0) + seconds
        self._say(f"trained in {wall:.0f} s; where the time went (all epochs in the log): "
                  f"{Stopwatch.describe(breakdown)}")
        fit_pattern_decisions(self.out, state.validation.runs, self.progress)
        model = load_model(self.out)
        model.log = {**state.header, "epochs": state.log.entries, "wall_s": wall,
                     "network_sample_updates": self.updates, "breakdown_s": breakdown, "averaged": averaged}
        return model


def train(d0: Sequence[Run], config: Any, out: Path | None = None, settings: TrainingConfig = TrainingConfig(),
          progress: Callable[[str], None] | None = None,
          d0_saved: Callable[[], None] | None = None, threads: int = 2,
          epoch_threads: Callable[[], int] | None = None, executor=None) -> Model:
    """Train the novice on D0 and improve it with DAgger (:class:`DaggerTrainer`, every round); resumable in
    ``out``, or in a temporary folder where ``out`` is None. Returns the trained model (its ``log`` the
    training's). ``d0_saved`` is called once the D0 stage is on disk (another training may then start from it:
    :func:`start_from`). ``executor`` (:func:`~qbot_lab.data.executors.make_executor`, entered here) runs the
    validation runs and rollouts in place of this process' ``threads``; the model's bits are the same."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="qbot_lab-model-") if out is None else nullcontext(out) as folder, \
            executor if executor is not None else nullcontext() as engine:
        trainer = DaggerTrainer(d0, config, Path(folder), settings, progress, threads, epoch_threads,
                                engine).start()
        if d0_saved is not None:
            d0_saved()
        while trainer.round_num < settings.dagger_epochs:
            trainer.extend_and_update()
        model = trainer.finish()
    if out is None:
        model.folder = None
    return model


def start_from(source: Path, out: Path) -> None:
    """Give the training in ``out`` the D0 stage of the one in ``source`` (its experts, its D0 novice and epoch 0
    of its log), so that a training on the same D0 with the same settings but DAgger's rollouts resumes after
    epoch 0 instead of repeating it (the reproduction's lab-rollout model); nothing where ``out`` has a log."""
    source, out = Path(source), Path(out)
    if (out / "log.json").exists():
        return
    out.mkdir(parents=True, exist_ok=True)
    for name in ("expert.json", "novice_d0.pt", "novice_d0.json"):
        write_bytes(out / name, (source / name).read_bytes())
    saved = json.loads((source / "log.json").read_text(encoding="utf-8"))  # last: it marks the stage as done
    epochs = [{**entry, "copied_from": source.name} for entry in saved["epochs"] if entry["epoch"] == 0]
    write_bytes(out / "log.json", json.dumps({**saved, "epochs": epochs}, indent=1).encode())


class DaggerRounds:
    """Algorithm 1's outer loop, one round at a time: the mixing schedule ``beta`` and the draws that pick the
    samples it labels whatever the agreement, shared by the rounds of one training in order."""

    def __init__(self, settings: TrainingConfig):
        self.beta = BetaSchedule(settings.beta, settings.beta_decay)
        self.rng = np.random.default_rng([settings.seed, 7])

    def run(self, state: DaggerRun, epoch: int) -> tuple[dict[str, Any], int]:
        """DAgger round ``epoch`` on ``state``; returns its log entry and the network-sample updates it spent."""
        s, expert, novice, settings, beta, watch = state, state.expert, state.novice, state.settings, self.beta, \
            state.watch
        t0 = time.perf_counter()
        if s.epoch_threads is not None:
            s.threads = s.epoch_threads()
        with watch("rollouts"):
            runs = rollouts(s.config, s.classes, settings.rollouts, settings.seed, epoch,
                            driver=novice if settings.in_the_loop else None, threads=s.threads, executor=s.executor)
        masks, decided, differ = [], 0, 0
        with watch("labelling"):
            for run in runs:
                both, wrong = disagreement(expert, novice, run)
                take = wrong | (both & (self.rng.random(run.samples) < beta(epoch - 1)))
                masks.append(take)
                decided, differ = decided + int(both.sum()), differ + int(wrong.sum())
            xn, yn = training_samples(runs, expert, novice, masks=masks)
        with watch("io"):
            record_aggregate(s.out, epoch, runs, masks)
        with watch("retrain"):
            s.xa, s.ya = np.concatenate([s.xa, xn], axis=1), np.concatenate([s.ya, yn], axis=1)
            x, y = retraining_set(s.x0, s.y0, s.xa, s.ya, xn.shape[1], settings.replay,
                                  np.random.default_rng([settings.seed, 13, epoch]))
            losses = novice.partial_fit(x, y, epochs=settings.retrain_epochs, batch=settings.batch,
                                        lr=settings.lr * settings.lr_decay**epoch, seed=settings.seed + epoch).losses_
        updates = len(novice.specs) * x.shape[1] * settings.retrain_epochs
        with watch("calibration"):
            novice.calibrate(s.calibration)
        with watch("io"):
            novice.save(s.out, f"round-{epoch:03d}")
        scored = None
        if epoch % settings.validate_every == 0 or epoch == settings.dagger_epochs:
            with watch("validation"):
                scored = s.validation.score(novice)
        entry = {"epoch": epoch, "loss": losses[-1] if losses else None, "samples_aggregated": int(xn.shape[1]),
                 "aggregate_size": int(s.x0.shape[1] + s.xa.shape[1]), "retrained_on": int(x.shape[1]),
                 "disagreement_rate": differ / max(decided, 1),
                 "beta": beta(epoch - 1), "train_s": time.perf_counter() - t0, "validation": scored,
                 "timings_s": watch.split()}
        s.log.add(entry, s.header)
        validated = "" if scored is None else f", validation {100 * scored['accuracy']:.1f} %"
        s.say(f"DAgger epoch {epoch}/{settings.dagger_epochs}: disagreement {100 * entry['disagreement_rate']:.1f} %, "
              f"+{entry['samples_aggregated']} samples{validated}")
        return entry, updates


def dagger_epochs(state: DaggerRun, last: int) -> int:
    """DAgger rounds ``last + 1 .. settings.dagger_epochs`` on ``state``; returns the network-sample updates
    spent (networks x samples x passes)."""
    rounds, updates = DaggerRounds(state.settings), 0
    for epoch in range(last + 1, state.settings.dagger_epochs + 1):
        updates += rounds.run(state, epoch)[1]
    return updates


def save_final_novice(state: DaggerRun, last: int, extra: dict[str, Any]) -> dict[str, Any] | None:
    """Write the final DAgger novice (``dagger``, with ``extra`` in its JSON): round ``last``'s networks, or with
    ``training.average_rounds`` k > 1 the mean of rounds ``last - k + 1 .. last`` (``round-NNN``, the D0 stage
    never among them), calibrated again and scored on the validation runs. Returns the average's rounds and
    validation (None for one round); ``state.novice`` is the final novice afterwards."""
    rounds = final_rounds(last, state.settings.average_rounds)
    averaged = None
    if len(rounds) > 1:
        state.novice = averaged_novice(state.out, rounds, state.calibration)
        averaged = {"rounds": rounds, "validation": state.validation.score(state.novice)}
        state.say(f"the DAgger novice: the mean of rounds {rounds[0]}-{rounds[-1]}'s networks, validation "
                  f"{100 * averaged['validation']['accuracy']:.1f} %")
    state.novice.save(state.out, "dagger", extra={**extra, **({"averaged": averaged} if averaged else {})})
    return averaged


def final_rounds(last: int, count: int) -> list[int]:
    """The DAgger rounds whose networks make the final novice: the last ``count`` up to round ``last``, never the
    D0 stage (round 0)."""
    return list(range(max(1, last - count + 1), last + 1))


def averaged_novice(folder: Path, rounds: Sequence[int], calibration: Sequence[Run]) -> Novice:
    """The novice whose networks are the mean of DAgger rounds ``rounds``' (``round-NNN`` in ``folder``; the
    scaling of the last), calibrated on ``calibration`` (the training's D0 runs)."""
    saved = [Novice.load(folder, f"round-{r:03d}") for r in rounds]
    novice = saved[-1]
    novice.net.average_parameters([n.net for n in saved])
    novice.calibrate(calibration)
    return novice


def retraining_set(x0: np.ndarray, y0: np.ndarray, xa: np.ndarray, ya: np.ndarray, new: int, replay: int,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """What an epoch retrains on: all of D (D0 ``x0``/``y0`` and the aggregate ``xa``/``ya``, whose last ``new``
    samples are this epoch's), or with ``replay`` > 0 the new samples and ``replay`` others drawn from the rest."""
    older = x0.shape[1] + xa.shape[1] - new
    if replay == 0 or older <= replay:
        return np.concatenate([x0, xa], axis=1), np.concatenate([y0, ya], axis=1)
    pick = np.sort(rng.choice(older, replay, replace=False))
    from_d0, from_aggregate = pick[pick < x0.shape[1]], pick[pick >= x0.shape[1]] - x0.shape[1]
    fresh = slice(xa.shape[1] - new, None)
    return (np.concatenate([x0[:, from_d0], xa[:, from_aggregate], xa[:, fresh]], axis=1),
            np.concatenate([y0[:, from_d0], ya[:, from_aggregate], ya[:, fresh]], axis=1))


def plot_log(entries: list[dict], path: Path) -> None:
    """DAgger's progress (disagreement and validation accuracy per epoch) as a PNG."""
    from qbot_lab.figures import pyplot, save_png

    plt = pyplot()
    epochs = [e["epoch"] for e in entries]
    scored = [e for e in entries if e["validation"] is not None]  # training.validate_every
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    a.plot(epochs[1:], [100 * e["disagreement_rate"] for e in entries[1:]], "o-", label="rollout disagreement")
    a.plot([e["epoch"] for e in scored], [100 * (1 - e["validation"]["sample_agreement"]) for e in scored], "s--",
           label="validation disagreement")
    a.set(xlabel="DAgger epoch", ylabel="% of samples", title="novice vs expert, per sample")
    a.legend()
    b.plot([e["epoch"] for e in scored], [100 * e["validation"]["accuracy"] for e in scored], "o-")
    b.set(xlabel="DAgger epoch", ylabel="% runs correct", title="validation accuracy (per run)")
    fig.tight_layout()
    save_png(fig, path)
