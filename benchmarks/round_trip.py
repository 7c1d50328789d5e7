"""Runs exported to every format and imported back: decided as the originals are, with the same signals?

    python benchmarks/round_trip.py --model MODEL --data DATASET [--method dagger] [--rate 50]

For each format ``qbot-lab export`` writes, exports the dataset's runs, imports them, and prints how many runs get
the same decision (class, member and alarm time) from the model as the dataset's own runs, and the largest
difference of the imported speeds and turn rates from the originals in units of one encoder count over a sample
(the encoders' quantum: 0 where every bit survives).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--method", default="dagger")
    parser.add_argument("--rate", type=float, default=50.0)
    args = parser.parse_args()
    from qbot_lab.data.dataset import Dataset
    from qbot_lab.diagnosis.models import load_model
    from qbot_lab.recordings.recording import Kinematics
    from qbot_lab.recordings.transfer import EXPORT_FORMATS, export_runs, import_recordings

    model, dataset = load_model(args.model), Dataset(args.data)
    runs = [(Path(e["file"]).stem, dataset.run(i)) for i, e in enumerate(dataset.entries)]
    direct = [model.classify(run, args.method) for _, run in runs]
    kinematics = Kinematics()
    quantum = 0.5 * kinematics.wheel_radius * kinematics.rad_per_count / float(
        runs[0][1].meta["config"]["sim"]["sample_time"])
    print(f"{len(runs)} runs of {args.data}, model {args.model} ({args.method}); encoders at {args.rate:g} Hz")
    print(f"{'format':<12} {'same decision':>13} {'max |dv| (counts)':>18} {'export s':>9} {'import s':>9}")
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        for fmt in EXPORT_FORMATS:
            start = time.perf_counter()
            manifest = export_runs(runs, scratch / fmt, fmt, args.rate)
            exported = time.perf_counter() - start
            start = time.perf_counter()
            import_recordings(manifest, scratch / "back")
            imported = time.perf_counter() - start
            back = list(Dataset(scratch / "back"))
            same = sum(model.classify(b, args.method) == d for b, d in zip(back, direct))
            error = max(max(np.abs(b.v - r.v).max(), np.abs(b.yaw_rate - r.yaw_rate).max())
                        for b, (_, r) in zip(back, runs)) / quantum
            print(f"{fmt:<12} {same:>9}/{len(runs)} {error:>18.3g} {exported:>9.1f} {imported:>9.1f}")
            shutil.rmtree(scratch / fmt)
            shutil.rmtree(scratch / "back")


if __name__ == "__main__":
    main()
