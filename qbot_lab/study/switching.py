"""The switching-fault experiment (paper Figs. 5 and 10): one run, the fault class changes every segment, and
the online classifier is watched as it follows."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.data.platforms import get_platform, platform_of
from qbot_lab.diagnosis.novice.causal import Novice
from qbot_lab.diagnosis.novice.online import OnlineClassifier
from qbot_lab.runs import Run, save_run, write_bytes

__all__ = ["switching_run", "follow", "plot_switching", "switching_experiment", "describe_segments"]

#: A decision counts as reached once it has held for this long (s).
HOLD = 5.0


def switching_run(config: Any, seed: int, sequence=("motor", "fdi", "delay"), segment: float = 90.0) -> Run:
    """Simulate ``len(sequence)`` segments of ``segment`` s, one fault class each, on the platform whose
    configuration ``config`` is (the QBot testbed or the CAV platoon)."""
    platform = get_platform(platform_of(config))
    return platform.run(platform.switching(config, sequence, segment), [seed], 1)[0]


def follow(novice: Novice, run: Run) -> dict[str, Any]:
    """Feed ``run`` to an :class:`OnlineClassifier` sample by sample; per segment, the share of correct decisions
    and the time from the switch to a correct decision that then holds for ``HOLD`` s."""
    online = OnlineClassifier(novice, run.robots)
    gyro = run.gyro if run.gyro is not None else np.zeros_like(run.yaw_rate)  # a CAV run has none, nor needs it
    steps = [online.step(run.v[:, k], run.yaw_rate[:, k], gyro[:, k], run.msg_seq[:, k]) for k in range(run.samples)]
    decisions = np.array([s.index for s in steps])
    norms = np.stack([s.norms for s in steps], axis=1)
    dt = run.t[1] - run.t[0]
    hold = int(round(HOLD / dt))
    segments = []
    for seg in run.meta["fault"]["segments"]:
        inside = np.flatnonzero((run.t >= seg["start"]) & (run.t < seg["end"]))
        correct = decisions[inside] == novice.classes_.index(seg["name"])
        reached = None
        for i in range(len(inside)):
            if correct[i : i + hold].all() and i + hold <= len(inside):
                reached = float(run.t[inside[i]] - seg["start"])
                break
        segments.append({"class": seg["name"], "location": seg.get("location"), "start": seg["start"],
                         "correct_fraction": float(correct.mean()), "time_to_correct_s": reached})
    return {"t": run.t.tolist(), "decisions": decisions.tolist(), "norms": norms.tolist(),
            "classes": novice.classes_, "segments": segments}


def plot_switching(result: dict[str, Any], path: Path) -> None:
    """The residual norms of every class over the run, with the switches (Fig. 10 analogue), as PNG."""
    from qbot_lab.figures import pyplot, save_png

    plt = pyplot()
    t, norms = np.array(result["t"]), np.array(result["norms"])
    fig, ax = plt.subplots(figsize=(9, 3.6))
    for name, row in zip(result["classes"], norms):
        ax.plot(t, row, label=f"E, {name} networks")
    for seg in result["segments"]:
        ax.axvline(seg["start"], color="0.5", lw=0.8, ls="--")
        ax.text(seg["start"] + 1, np.nanmax(norms) * 0.8, f"{seg['class']} at {seg['location']}", fontsize=8)
    ax.set(xlabel="time (s)", ylabel="residual norm, window w = 100", yscale="log",
           title="online classification of a switching fault")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    save_png(fig, path)


def switching_experiment(model: Path, seed: int, out: Path, segment: float = 90.0) -> dict[str, Any]:
    """The whole experiment with a trained model folder's DAgger novice: simulate, follow, and write
    ``switching_run.npz``, ``switching.json`` and ``switching.png`` into ``out``; returns the result."""
    import json

    from qbot_lab.diagnosis.models import experiment_config

    novice = Novice.load(model)
    run = switching_run(experiment_config(model), seed, segment=segment)
    result = follow(novice, run)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    save_run(run, out / "switching_run.npz")
    write_bytes(out / "switching.json", json.dumps(result).encode())
    plot_switching(result, out / "switching.png")
    return result


def describe_segments(result: dict[str, Any]) -> list[str]:
    """One line per segment: class, location, share of correct samples, time to a correct held decision."""
    lines = []
    for seg in result["segments"]:
        reached = "never" if seg["time_to_correct_s"] is None else f"{seg['time_to_correct_s']:.1f} s"
        lines.append(f"{seg['start']:6.0f} s  {seg['class']:<6} at {seg['location']:<13} correct "
                     f"{100 * seg['correct_fraction']:5.1f} % of samples; correct decision (held {HOLD:.0f} s) "
                     f"after {reached}")
    return lines
