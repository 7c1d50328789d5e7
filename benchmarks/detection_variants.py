"""Other detection statistics on a finished ``reproduce --detection`` folder: a novice's lab-tier detection, adapted
on the folder's unlabelled lab runs as ``calibrate_unlabelled`` does, with the statistic's window shortened, and
as a CUSUM of the per-robot statistic (each robot's relative norm over its healthy level, less a drift, summed and
floored at 0), against the statistic as it is; each robot alarms at its own threshold, as the adapted detectors do.

python benchmarks/detection_variants.py --reproduction R [--method dagger] [--windows 20,30,50] [--drifts 1.2]

Prints, per variant: the threshold, false alarms of the folder's healthy lab runs, detected faulty runs (those
alarmed before their onset counted apart), and the delay from onset to alarm (median, 95th percentile, s).
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from qbot_lab.data.dataset import Dataset
from qbot_lab.diagnosis import detection
from qbot_lab.diagnosis.models import load_model
from qbot_lab.errors import QbotLabError


def cusum(statistics: np.ndarray, level: np.ndarray, drift: float) -> np.ndarray:
    """Per robot (rows), S(k) = max(0, S(k - 1) + x(k) / level - drift); NaN where ``statistics`` has no window."""
    x = np.nan_to_num(statistics / level[:, None], nan=0.0) - drift
    out, total = np.empty_like(x), np.zeros(x.shape[0])
    for k in range(x.shape[1]):
        total = np.maximum(0.0, total + x[:, k])
        out[:, k] = total
    out[:, np.isnan(statistics).all(axis=0)] = np.nan
    return out


def score(name: str, unlabelled, healthy, faulty, onsets, dt: float, hold: int) -> None:
    """One variant's line: calibrated on ``unlabelled`` (per-robot statistics), scored on the others."""
    try:
        detector = detection.calibrate_unlabelled(unlabelled, dt, hold=hold)
    except QbotLabError as exc:
        print(f"{name:24s} not calibrated: {exc}")
        return
    false = sum(detector.alarm(detector.watch(s)) is not None for s in healthy)
    alarms = [detector.alarm(detector.watch(s)) for s in faulty]
    delays = np.array([a * dt - onset for a, onset in zip(alarms, onsets) if a is not None])
    early = int(np.sum(delays < 0))
    print(f"{name:24s} threshold {detector.threshold:7.2f}  false alarms {false}/{len(healthy)}  detected "
          f"{len(delays)}/{len(faulty)} ({early} before the onset)  delay median {np.median(delays):.2f} s, "
          f"p95 {np.percentile(delays, 95):.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reproduction", type=Path, required=True)
    parser.add_argument("--method", default="dagger", help="a novice of the model (dagger, novice_d0)")
    parser.add_argument("--windows", default="20,30,50", help="shorter statistic windows, samples")
    parser.add_argument("--drifts", default="1.2", help="CUSUM drifts, in healthy levels")
    args = parser.parse_args()
    novice = load_model(args.reproduction / "model").classifiers[args.method]
    sets = {name: list(Dataset(args.reproduction / "data" / name))
            for name in ("unlabelled_lab", "healthy_lab", "onset_lab")}
    dt = float(sets["healthy_lab"][0].t[1] - sets["healthy_lab"][0].t[0])
    onsets = [float(run.meta["fault"].get("onset", 0.0)) for run in sets["onset_lab"]]
    full = novice.params

    def statistics(window: int) -> dict[str, list[np.ndarray]]:
        novice.params = dataclasses.replace(full, window=window)
        return {name: [detection.robot_statistics(novice, run) for run in runs] for name, runs in sets.items()}

    def variant(name: str, s: dict[str, list[np.ndarray]], change: Callable[[np.ndarray], np.ndarray],
                hold: int) -> None:
        score(name, *[[change(x) for x in s[key]] for key in sets], onsets, dt, hold)

    for window in [full.window, *(int(w) for w in args.windows.split(","))]:
        s = statistics(window)
        variant(f"window {window}", s, lambda x: x, detection.DEFAULT_HOLD)
        if window == full.window:
            means = np.array([[np.nanmean(row) for row in x] for x in s["unlabelled_lab"]])
            level = np.nanpercentile(means, 25, axis=0)
            for drift in (float(d) for d in args.drifts.split(",")):
                variant(f"window {window}, CUSUM {drift}", s, lambda x, d=drift, lv=level: cusum(x, lv, d), 1)
    novice.params = full


if __name__ == "__main__":
    main()
