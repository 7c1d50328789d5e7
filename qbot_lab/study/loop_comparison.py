"""``qbot-lab closed-loop``: every class of a trained model, and healthy runs, under four drivers (``none``,
``oracle``, the D0 novice, the DAgger novice), the policies acting on their held decisions, scored as in
:mod:`qbot_lab.loop.engine` (on healthy runs every mitigation ordered is a false one: a novice with a calibrated
detector acts only on alarms); the results as ``closed_loop.json`` and a figure of spacing error over time."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qbot_lab.loop.engine import loop_scores, loop_seeds, run_closed_loop, spacing_errors
from qbot_lab.loop.drivers import ClassifierDriver, Driver, NoMitigation, Oracle
from qbot_lab.diagnosis.open_set import UNKNOWN
from qbot_lab.errors import QbotLabError
from qbot_lab.folders import claim_folder, read_json
from qbot_lab.runs import write_bytes
from qbot_lab.study.open_set import check_zoo

if TYPE_CHECKING:
    from qbot_lab.diagnosis.models import Model

__all__ = ["DRIVERS", "make_driver", "loop_model", "closed_loop", "plot_spacing"]

#: The drivers compared, in order.
DRIVERS = ("none", "oracle", "novice_d0", "dagger")


def make_driver(name: str, model: Model, hold: float, latch: bool = True) -> Driver:
    """Driver ``name`` of :data:`DRIVERS`; the novices online as the loaded ``model`` streams them, with its
    detector and unknown answer where it has them (``hold`` and ``latch`` as
    :class:`~qbot_lab.loop.drivers.ClassifierDriver` takes them)."""
    if name == "none":
        return NoMitigation()
    if name == "oracle":
        return Oracle()
    return ClassifierDriver(model.streamer(name), name, model.config.sim.sample_time, hold, latch)


def closed_loop(model: Path, out: Path, per_class: int = 40, seed: int = 0, hold: float = 2.0, latch: bool = True,
                threads: int = 2, progress: Callable[[str], None] | None = None, executor=None,
                zoo: Sequence[str] = (), lab_scale: float = 0.0, detectors: str = "training") -> dict:
    """Every class of ``model``, the fault-zoo classes ``zoo`` it does not know (for them the right decision is
    ``unknown``) and healthy runs under each of :data:`DRIVERS`, ``per_class`` held-out runs each; writes
    ``closed_loop.json`` and ``spacing.png`` into ``out``. Each (driver, class) batch runs here on ``threads``
    MuJoCo threads, or as a task of ``executor`` (:mod:`qbot_lab.data.executors`; the same results), on the
    model's tier or the lab tier times ``lab_scale``, the novices alarming with the ``detectors`` set
    (:func:`loop_model`), and is kept in ``out/parts`` as it finishes, so an interrupted call resumes;
    ``out/asked.json`` holds the settings, and a folder asked otherwise is refused."""
    from qbot_lab.data.executors import InlineExecutor

    say = progress or (lambda text: None)
    out, model = Path(out), Path(model)
    # its calibrations too: a corrupt one, or a detector set it lacks, is refused before the folder is claimed
    trained, config = loop_model(model, lab_scale, detectors)
    novice = trained["dagger"]
    check_zoo(zoo, novice.classes_, required=False)
    classes, window = [*novice.classes_, *zoo, "none"], novice.params.window  # the healthy runs last
    settings = {"per_class": per_class, "seed": seed, "hold_s": hold, "latch": latch}
    if zoo:  # a study without zoo classes, on the model's tier with its training-tier detectors, is asked as
        settings["zoo"] = list(zoo)  # before those settings existed
    if lab_scale:
        settings["lab_scale"] = float(lab_scale)
    if detectors != "training":
        settings["detectors"] = detectors
    asked = {**settings, "model": str(model.resolve())}
    with executor if executor is not None else InlineExecutor() as engine:  # reached before anything is written
        differs = "another model, per-class count, seed, hold, latch, zoo, tier or detector set"
        if claim_folder(out, "asked.json", asked, "closed-loop study", QbotLabError, differs=differs) is None:
            write_bytes(out / "asked.json", json.dumps({"asked": asked}).encode())
        (out / "parts").mkdir(exist_ok=True)
        parts = {(name, label): read_json(out / "parts" / f"{name}-{label}.json") for name in DRIVERS
                 for label in classes if (out / "parts" / f"{name}-{label}.json").is_file()}
        parts = {key: saved for key, saved in parts.items() if saved.get("settings") == settings}
        drivers = {name: make_driver(name, trained, hold, latch) for name in DRIVERS}
        tasks = [(name, label, config, drivers[name], loop_seeds(seed, label, per_class),
                  1 if executor is not None else threads, window, settings,
                  UNKNOWN if label in zoo and name != "oracle" else label)  # the oracle names even a zoo fault
                 for name in DRIVERS for label in classes if (name, label) not in parts]
        for name, label, saved in engine.map_unordered(_loop_part, tasks):
            write_bytes(out / "parts" / f"{name}-{label}.json", json.dumps(saved).encode())
            parts[name, label] = saved
            s = saved["scores"]
            say(f"{name:>9} / {label:<6} spacing rms {s['spacing_rms']:.3f} m, closest {s['closest']:.2f} m, "
                f"collisions {s['collisions']}, correct {100 * s['correct_decisions']:.0f} %, "
                f"mitigated {s['mitigated']}/{per_class} runs")
    results: dict = {"classes": classes, "drivers": {name: {label: parts[name, label]["scores"] for label in classes}
                                                     for name in DRIVERS}, **settings, "model": str(model)}
    curves = {label: {name: parts[name, label]["rms_over_time"] for name in DRIVERS} for label in classes}
    write_bytes(out / "closed_loop.json", json.dumps(results, indent=1).encode())
    plot_spacing(curves, config.sim.sample_time, out / "spacing.png")
    return results


def loop_model(model: Path, lab_scale: float = 0.0, detectors: str = "training") -> tuple[Model, Any]:
    """The trained ``model`` with the detector set its drivers raise alarms with (:meth:`Model.using`) and the
    experiment its loop runs: the model's own (its D0's tier), or moved to the lab tier times ``lab_scale``
    (:func:`qbot_lab.sim.config.lab_tier`), where a lab's adapted or commissioned detectors belong."""
    from qbot_lab.diagnosis.models import load_model
    from qbot_lab.sim.config import ExperimentConfig, lab_tier

    trained = load_model(model).using(detectors)
    if lab_scale and not isinstance(trained.config, ExperimentConfig):
        raise QbotLabError("only a QBot model's loop has a lab tier (--lab-scale)")
    return trained, lab_tier(trained.config, lab_scale)


def _loop_part(task) -> tuple[str, str, dict]:
    """One (driver, class) batch of the closed loop (an executor's task): its scores and spacing error."""
    name, label, config, driver, seeds, threads, window, settings, right = task
    batch = run_closed_loop(config.replace(fault={"name": label}), seeds, driver, threads)
    error, _ = spacing_errors(batch)
    return name, label, {"settings": settings, "scores": loop_scores(batch, window, right),
                         "rms_over_time": np.sqrt(np.mean(error**2, axis=(0, 1))).tolist()}


def plot_spacing(curves: dict, sample_time: float, path: Path) -> None:
    """Spacing error (RMS over runs and followers) against time, one panel per class (four to a row), one line per
    driver."""
    from qbot_lab.figures import pyplot, save_png

    plt = pyplot()
    columns = min(4, len(curves))
    rows = -(-len(curves) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 2.8 * rows), sharey=True, squeeze=False)
    for ax, (label, drivers) in zip(axes.flat, curves.items()):
        for name, rms in drivers.items():
            ax.plot(np.arange(len(rms)) * sample_time, rms, lw=1.0, label=name)
        ax.set(title="healthy" if label == "none" else f"class {label}", xlabel="time (s)")
    for ax in axes.flat[len(curves):]:
        ax.set_axis_off()
    for row in axes:
        row[0].set_ylabel("spacing error, RMS (m)")
    axes.flat[len(curves) - 1].legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, path)
