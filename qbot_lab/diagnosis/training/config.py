"""How the novice is trained: the ``[training]`` settings of ``training/*.toml`` and DAgger's mixing schedule."""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from qbot_lab.config import check_bool, check_positive, from_mapping, read_toml
from qbot_lab.errors import QbotLabError

__all__ = ["TrainingConfig", "ROLLOUT_TIERS", "MIXED_LAB_SCALES", "YAW_SIGNALS", "load_training_config",
           "resume_conflicts", "BetaSchedule", "rollout_config", "Stopwatch"]

#: Where DAgger's rollouts may come from.
ROLLOUT_TIERS = ("design", "lab", "mixed")
#: With ``rollout_tier = "mixed"``: the lab departures' multiples the rollouts are spread over (0: the design tier).
MIXED_LAB_SCALES = (0.0, 0.5, 1.0, 1.5, 2.0)
#: The yaw-rate channels an expert may read, and their signal letters (see
#: :func:`qbot_lab.diagnosis.operators.fir.signal`).
YAW_SIGNALS = {"encoders": "w", "gyro": "g"}


@dataclass(frozen=True)
class TrainingConfig:
    """How the novice is trained (``training/quick.toml``, ``training/paper.toml``).

    The experts' FIR orders are chosen by validation on D0 (as ``qbot-lab expert`` does), not set here.

    Parameters
    ----------
    history : int
        Samples of past and present input the networks see (4 s covers the longest delay).
    older, older_step : int
        Further samples of older input the networks see, every ``older_step`` samples before those (0: none): a
        relation that remembers longer than ``history`` (the CAV platoon's slowest: about 60 s) at a fraction
        of the inputs a full-rate history would take.
    hidden : tuple of int
        Hidden layer widths of every network (paper: six of 128).
    linear : bool
        A linear path beside every network's layers, fitted by least squares before the first pass, so that
        estimates extrapolate linearly beyond D0's range of speeds (the paper's networks have none).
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
    replay : int
        0: each DAgger epoch retrains on all of D, D0 included (Algorithm 1's "train on D"). N > 0: on the epoch's
        new samples plus N samples drawn afresh from the rest of D (per network-input sample, without
        replacement), an approximation that keeps an epoch's retraining cost fixed as D grows.
    validation_per_class : int
        Fresh simulated runs per class scored after the D0 stage and DAgger's epochs.
    validate_every : int
        Score them after every ``validate_every``-th DAgger epoch and after the last (1: after every epoch). They
        change nothing in the training, only its log; scoring them costs as much as labelling as many rollouts.
    search_per_class : int
        D0 runs per class, at most, that the experts' order search reads (evenly spread; the chosen experts are
        then fitted on all of D0): the search fits dozens of candidate experts, so its cost would grow with D0.
    batch, lr : int, float
        Minibatch size and Adam learning rate.
    lr_decay : float
        DAgger round e retrains at ``lr * lr_decay**e`` (1: every round at ``lr``). Each round's retraining
        starts a fresh Adam, whose first steps are of about ``lr`` whatever the networks have learnt, so the
        rounds' networks move apart by more than the expert's margins on weak faults; a decay makes the later
        rounds refine what the earlier ones learnt.
    beta : float
        Initial chance that the expert labels a sample regardless of agreement; decays as beta * decay^epoch.
    beta_decay : float
        Its decay per epoch.
    seed : int
        Seed of the weights, the shuffles and the rollouts' runs.
    rollout_tier : str
        Where DAgger's rollouts come from: ``"design"`` (D0's own configuration), ``"lab"`` (the same with the
        packaged lab preset's departures) or ``"mixed"`` (each rollout in one of the tiers of
        :data:`MIXED_LAB_SCALES`, by its seed: a randomised tier, so that the novice meets departures on both
        sides of the lab's); QBot platform only but for ``"design"``. The expert labels them from their measured
        outputs alone; the validation runs stay in D0's configuration.
    rollout_fault_scales : tuple of float
        The motor-noise and FDI amplitudes' multiples the rollouts are spread over, in every rollout tier (each
        rollout in one pair of tier and multiple, by its seed; default 1: D0's amplitudes), so that the novice
        meets weaker faults than D0's. The rollouts are unlabelled, so any amplitude is allowed; the expert's
        labels of a fault weaker than it can tell are what the novice then learns.
    average_rounds : int
        The final DAgger novice's networks are the mean of the last ``average_rounds`` rounds' (stochastic weight
        averaging, then calibrated again; 1: the last round's alone): one round's networks differ from the next's
        by more than the expert's margins on weak faults, and their mean keeps what the rounds share.
    yaw : str
        The yaw-rate channel the expert's operators (and so the novice's networks) read: ``"encoders"`` (the
        yaw rate from the wheel encoders, as the paper's velocity measurements) or ``"gyro"`` (QBot runs record
        one). The encoders' yaw rate comes from the same counts as the speed it helps to explain, so operators
        fitted on it learn their shared count noise; the gyro is an independent sensor.
    in_the_loop : bool
        DAgger with the novice in charge (QBot platform): each rollout's platoon is driven by the current
        novice's held decisions through the mitigation policies (:mod:`qbot_lab.loop`), and the expert labels the
        states the novice then sees. Off: the decisions change nothing and the rollouts come from D0's
        distribution.
    """

    history: int = 40
    older: int = 0
    older_step: int = 10
    hidden: tuple[int, ...] = (128, 128, 128, 128, 128, 128)
    linear: bool = False
    window: int = 100
    stride: int = 3
    d0_epochs: int = 4
    dagger_epochs: int = 4
    rollouts: int = 30
    retrain_epochs: int = 2
    replay: int = 0
    validation_per_class: int = 10
    validate_every: int = 1
    search_per_class: int = 100
    batch: int = 256
    lr: float = 1e-3
    lr_decay: float = 1.0
    beta: float = 0.0
    beta_decay: float = 0.5
    seed: int = 0
    rollout_tier: str = "design"
    rollout_fault_scales: tuple[float, ...] = (1.0,)
    average_rounds: int = 1
    yaw: str = "encoders"
    in_the_loop: bool = False

    def __post_init__(self) -> None:
        for name in ("history", "older_step", "window", "stride", "d0_epochs", "batch", "validation_per_class",
                     "validate_every", "search_per_class", "average_rounds"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise QbotLabError(f"training.{name} must be a positive whole number, got {value!r}")
        for name in ("older", "dagger_epochs", "rollouts", "retrain_epochs", "replay", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise QbotLabError(f"training.{name} must be a whole number >= 0, got {value!r}")
        if self.rollout_tier not in ROLLOUT_TIERS:
            raise QbotLabError(f"training.rollout_tier must be one of {', '.join(ROLLOUT_TIERS)}, "
                               f"got {self.rollout_tier!r}")
        scales = self.rollout_fault_scales
        if not scales or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < float("inf")
                             for v in scales):
            raise QbotLabError(f"training.rollout_fault_scales must be one or more positive numbers, got {scales!r}")
        if len(set(scales)) != len(scales):
            raise QbotLabError(f"training.rollout_fault_scales repeats a value: {list(scales)}")
        if self.yaw not in YAW_SIGNALS:
            raise QbotLabError(f"training.yaw must be one of {', '.join(YAW_SIGNALS)}, got {self.yaw!r}")
        check_bool("training.in_the_loop", self.in_the_loop)
        check_bool("training.linear", self.linear)
        if not (0.0 <= self.beta <= 1.0 and 0.0 <= self.beta_decay <= 1.0) or not 0 < self.lr < 1:
            raise QbotLabError("training.beta and beta_decay must lie in [0, 1], lr in (0, 1)")
        check_positive("training.lr_decay", self.lr_decay)
        if self.lr_decay > 1:
            raise QbotLabError(f"training.lr_decay must lie in (0, 1], got {self.lr_decay!r}")

    @classmethod
    def preset(cls, name: str) -> TrainingConfig:
        """A packaged preset by name (``quick``, ``paper``, ``lab``, ``loop``, ``cav``, ...) or a TOML file."""
        return load_training_config(name)

    def replace(self, **changes) -> TrainingConfig:
        """A copy with ``changes`` (checked as the constructor checks them)."""
        from dataclasses import replace

        return replace(self, **changes)


def load_training_config(path: Path | str | None) -> TrainingConfig:
    """The training configuration from a TOML file (table ``[training]``) or a packaged preset's name
    (``quick``, ``paper``, ``lab``, ...), or the defaults."""
    if path is None:
        return TrainingConfig()
    from qbot_lab.paths import config_path, training_preset

    path = config_path(path, preset=training_preset)
    values = read_toml(path)
    unknown = set(values) - {"training"}
    if unknown:
        raise QbotLabError(f"unknown table(s) {sorted(unknown)} in {path}; expected [training]")
    return from_mapping(values.get("training", {}), TrainingConfig, "training.")


#: The settings a training may change when it resumes in a folder: how many DAgger rounds, how often they are scored.
RESUME_FREE = ("dagger_epochs", "validate_every")
#: The settings of the D0 stage (its experts, samples, D0 novice and its validation): all that a folder holding
#: no DAgger round must share with a training resumed in it (a lab-rollout model starts from another's D0 stage).
D0_STAGE = ("history", "older", "older_step", "hidden", "linear", "window", "stride", "d0_epochs",
            "validation_per_class", "search_per_class", "batch", "lr", "seed", "yaw")


def resume_conflicts(saved: Any, settings: TrainingConfig, rounds: bool) -> list[str]:
    """The names of the settings ``settings`` changes from ``saved`` (a training log's ``settings``) where resuming
    with them would mix two trainings in one model: those of the D0 stage, and once a DAgger round is finished
    (``rounds``) every other but :data:`RESUME_FREE`. A setting ``saved`` lacks (added later) ran at its default;
    one this version does not know, or no mapping at all, is a :class:`~qbot_lab.errors.ConfigError`."""
    earlier = from_mapping(saved, TrainingConfig, "training.")
    names = [f.name for f in fields(TrainingConfig) if f.name not in RESUME_FREE] if rounds else D0_STAGE
    return [name for name in names if getattr(earlier, name) != getattr(settings, name)]


def rollout_config(config, settings: TrainingConfig):
    """The configuration DAgger's rollouts run in: D0's, D0's moved to the lab tier, or (``mixed``, or more than
    one of ``rollout_fault_scales``) a tuple of tiers that :func:`~qbot_lab.diagnosis.training.rollouts.rollouts`
    spreads the rollouts over by seed; refuses settings the platform cannot run (the lab tier, the closed loop and
    the fault multiples are the QBot testbed's)."""
    from qbot_lab.data.platforms import platform_of

    needs = [f"training.rollout_tier = {settings.rollout_tier!r}"] if settings.rollout_tier != "design" else []
    needs += ["training.in_the_loop"] if settings.in_the_loop else []
    scales = tuple(float(v) for v in settings.rollout_fault_scales)
    needs += [f"training.rollout_fault_scales = {list(scales)}"] if scales != (1.0,) else []
    if needs and platform_of(config) != "qbot":
        raise QbotLabError(f"{needs[0]} needs the QBot platform, not {platform_of(config)!r}")
    from qbot_lab.sim.config import fault_scaled, lab_tier

    lab_scales = {"design": (0.0,), "lab": (1.0,), "mixed": MIXED_LAB_SCALES}[settings.rollout_tier]
    tiers = tuple(lab_tier(config, scale) for scale in lab_scales)
    if scales != (1.0,):
        tiers = tuple(tier if s == 1.0 else fault_scaled(tier, s) for tier in tiers for s in scales)
    return tiers[0] if len(tiers) == 1 else tiers


class BetaSchedule:
    """beta_i = beta * decay^i: the chance, in epoch i, that the expert labels a sample whatever the agreement."""

    def __init__(self, beta: float, decay: float):
        self.beta, self.decay = beta, decay

    def __call__(self, epoch: int) -> float:
        return self.beta * self.decay**epoch


class Stopwatch:
    """Wall time per named part of a training (s): ``with watch("rollouts"): ...`` adds to that part."""

    #: The parts, in the order a training passes through them.
    PARTS = ("expert_fit", "validation_runs", "d0_labelling", "d0_passes", "rollouts", "labelling", "retrain",
             "calibration", "validation", "io")

    def __init__(self):
        self.parts: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, part: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.parts[part] = self.parts.get(part, 0.0) + time.perf_counter() - start

    def split(self) -> dict[str, float]:
        """The time per part since the last split (and reset)."""
        parts, self.parts = self.parts, {}
        return {part: parts[part] for part in self.PARTS if part in parts}

    @staticmethod
    def describe(parts: dict[str, float]) -> str:
        """``rollouts 12.3 s (40 %), ...``, largest first."""
        total = sum(parts.values()) or 1.0
        return ", ".join(f"{k} {v:.1f} s ({100 * v / total:.0f} %)"
                         for k, v in sorted(parts.items(), key=lambda kv: -kv[1]))
