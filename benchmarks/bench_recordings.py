"""Import throughput: runs of 50 s a second, on one core, from each format ``qbot-lab export`` writes.

    python benchmarks/bench_recordings.py [--runs 40] [--repeats 5] [--data DIR]

Simulates ``--runs`` lab-tier runs of 50 s (or takes a dataset's), exports them at the Kobuki's 50 Hz to every
format, then times ``qbot-lab import`` of each folder (reading, conversion to runs, the dataset's files written)
``--repeats`` times and prints the median and range (target: 20 runs a second from MCAP), with the messages read a
second and, for MCAP, the same import through ``rosbags``' record-by-record reader (the index reader's gain).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from unittest import mock

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def lab_runs(count: int):
    from qbot_lab.sim.config import ExperimentConfig, lab_tier
    from qbot_lab.sim.experiment import simulate

    config = lab_tier(ExperimentConfig())
    names = ("motor", "fdi", "delay", "none")
    return [(f"{names[i % 4]}-{i:05d}", run) for i in range(count)
            for run in simulate(config.replace(fault={"name": names[i % 4]}), [1000 + i])]


def timed_import(manifest: Path, scratch: Path) -> float:
    from qbot_lab.recordings.transfer import import_recordings

    out = scratch / "imported"
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    import_recordings(manifest, out)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--data", type=Path, help="export this dataset's runs instead of simulating")
    args = parser.parse_args()
    from qbot_lab.recordings.manifest import read_manifest
    from qbot_lab.recordings.transfer import EXPORT_FORMATS, export_runs, read_recording

    if args.data:
        from qbot_lab.data.dataset import Dataset

        dataset = Dataset(args.data)
        runs = [(Path(e["file"]).stem, dataset.run(i)) for i, e in enumerate(dataset.entries)][: args.runs]
    else:
        runs = lab_runs(args.runs)
    seconds = sum(run.t[-1] for _, run in runs) / len(runs)
    print(f"{len(runs)} runs of {seconds:.0f} s, {runs[0][1].robots} robots, encoders at 50 Hz; import on one core, "
          f"median [range] of {args.repeats}")
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        for fmt in EXPORT_FORMATS:
            manifest = export_runs(runs, scratch / fmt, fmt, 50.0)
            parsed = read_manifest(manifest)
            messages = sum(read_recording(parsed, run)[1] for run in parsed.runs)
            walls = [timed_import(manifest, scratch) for _ in range(args.repeats)]
            rates = [len(runs) / w for w in walls]
            print(f"{fmt:<12} {statistics.median(rates):7.1f} runs/s [{min(rates):.1f}-{max(rates):.1f}]  "
                  f"{messages / statistics.median(walls) / 1e6:.2f} M messages or readings/s")
            if fmt == "ros2-mcap":
                with mock.patch("qbot_lab.recordings.mcap_index.indexed_messages", return_value=None):
                    slow = [len(runs) / timed_import(manifest, scratch) for _ in range(max(1, args.repeats // 2))]
                print(f"{'':<12} {statistics.median(slow):7.1f} runs/s through rosbags' record-by-record reader: "
                      f"the index reader is {statistics.median(rates) / statistics.median(slow):.1f} x faster")
            shutil.rmtree(scratch / fmt)


if __name__ == "__main__":
    main()
