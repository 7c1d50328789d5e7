"""The closed loop's example video: a fault run under the DAgger novice, the chase camera on the faulty robot and
the held decision in the overlay."""

from __future__ import annotations

from pathlib import Path

from qbot_lab.loop.engine import loop_seeds, run_closed_loop
from qbot_lab.runs import fault_member

__all__ = ["example_video"]


def example_video(model: Path, seed: int, hold: float, path: Path, latch: bool = True, lab_scale: float = 0.0,
                  detectors: str = "training") -> str:
    """One motor-fault run (or the model's first fault class) under the DAgger novice of ``model``, on the tier
    and with the detectors the closed loop ran (:func:`qbot_lab.study.loop_comparison.loop_model`), written to
    ``path``; returns the codec."""
    from qbot_lab.study import loop_model, make_driver
    from qbot_lab.viz.render import RunRenderer, write_video

    trained, config = loop_model(model, lab_scale, detectors)
    classes = trained.classes_
    label = "motor" if "motor" in classes else next(c for c in classes if c != "none")
    driver = make_driver("dagger", trained, hold, latch)
    batch = run_closed_loop(config.replace(fault={"name": label}), loop_seeds(seed, label, 1), driver)
    run = batch.runs[0]
    member = fault_member(run.meta["fault"]) or 1
    captions = [f"dagger decides: {row[0].label}" + (f" at qbot{row[0].robot}" if row[0].robot else "")
                for row in batch.decisions]
    renderer = RunRenderer(run, camera="chase", follow=member - 1, captions=captions)
    try:
        return write_video((renderer.frame(i) for i in range(renderer.frames)), renderer.frames, path,
                           renderer.width, renderer.height, renderer.fps)
    finally:
        renderer.close()
