"""``qbot-lab import`` and ``export``: recordings into a dataset folder, and runs out to the formats labs use.

Both are all or nothing: every run is read and checked first, then the folder is written under a temporary name
beside the target and renamed into place, so a bad file leaves nothing behind and an existing folder is never
touched.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from qbot_lab.recordings.manifest import ImportManifest, manifest_text, read_manifest
from qbot_lab.recordings.recording import NS, Kinematics, Recording, RecordingError, from_run, to_run
from qbot_lab.runs import Run, current_umask, run_bytes

__all__ = ["EXPORT_FORMATS", "read_recording", "import_recordings", "export_runs", "EPOCH_NS"]

#: What ``qbot-lab export`` writes: format -> (manifest format, what each run becomes).
EXPORT_FORMATS = {
    "ros2-mcap": ("ros2", "a ROS 2 bag folder in MCAP storage, Kobuki-typed messages"),
    "ros2-sqlite": ("ros2", "a ROS 2 bag folder in SQLite3 storage"),
    "ros1": ("ros1", "a ROS 1 .bag file"),
    "quarc-mat": ("quarc-mat", "a folder of QUARC-style MAT files (v5), one per robot"),
    "quarc-csv": ("quarc-csv", "a folder of QUARC-style CSV files, one per robot"),
    "csv": ("csv", "a plain CSV file"),
}
#: Exported recordings start at 2026-01-01 00:00 UTC (a ROS time stamp cannot be negative).
EPOCH_NS = 1_767_225_600 * NS


def read_recording(manifest: ImportManifest, run: dict[str, Any]) -> tuple[Recording, int]:
    """One run of the manifest as a recording (the label and fault from the manifest), and the count of messages
    or readings read."""
    path, fmt = run["path"], manifest.format
    if fmt in ("ros1", "ros2"):
        from qbot_lab.recordings.ros import read_bag

        recording, count = read_bag(path, fmt, manifest.robots, manifest.reference, manifest.clock)
    else:
        if fmt in ("quarc-mat", "quarc-csv"):
            from qbot_lab.recordings.quarc import read_quarc

            if not Path(path).is_dir():
                raise RecordingError(f"run {path} is not a folder of QUARC logs")
            recording = read_quarc(path, fmt, manifest.robots)
        else:
            from qbot_lab.recordings.plain_csv import read_csv

            recording = read_csv(path, manifest.robots)
        count = sum(len(r.encoders.time_ns) for r in recording.robots)
    return dataclasses.replace(recording, label=run["label"], fault=run["fault"]), count


def _check_target(out: Path) -> Path:
    out = Path(out)
    if out.exists():
        raise RecordingError(f"{out} exists already; choose another --out (nothing is overwritten)")
    if not out.parent.is_dir() or not os.access(out.parent, os.W_OK | os.X_OK):
        raise RecordingError(f"cannot write into {out.parent}: not a writable folder")
    return out


def _publish(out: Path, fill: Callable[[Path], None]) -> None:
    """Make folder ``out`` by filling a temporary folder beside it and renaming it into place."""
    temporary = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        fill(temporary)
        os.chmod(temporary, 0o777 & ~current_umask())  # mkdtemp makes 0700
        os.rename(temporary, out)
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise


def import_recordings(manifest_path: Path, out: Path, progress: Callable[[int, int], None] | None = None
                      ) -> dict[str, Any]:
    """Import the manifest's runs into a new dataset folder ``out``; returns the dataset manifest."""
    from qbot_lab import __version__
    from qbot_lab.config import to_mapping
    from qbot_lab.data.dataset import DATASET_SCHEMA, MANIFEST, RUNS
    from qbot_lab.sim.config import ExperimentConfig

    out = _check_target(out)
    manifest = read_manifest(manifest_path)
    runs: list[tuple[str, Run]] = []
    for i, entry in enumerate(manifest.runs):
        recording, _ = read_recording(manifest, entry)
        runs.append((entry["name"], to_run(recording, manifest.kinematics, manifest.sample_time, manifest.spacing,
                                           what=f"run {entry['path']}")))
        if progress:
            progress(i + 1, len(manifest.runs))
    longest = max(run.samples for _, run in runs)
    config = ExperimentConfig().replace(
        sim={"sample_time": manifest.sample_time, "duration": round((longest - 1) * manifest.sample_time, 9)},
        platoon={"robots": len(manifest.robots), "spacing": manifest.spacing})
    entries = []
    files = {}
    for name, run in runs:
        data = run_bytes(run)
        file = f"{RUNS}/{name}.npz"
        files[file] = data
        entries.append({"file": file, "label": run.label, "seed": None, "fault": run.meta["fault"],
                        "sha256": hashlib.sha256(data).hexdigest(), "source": run.meta["source"]})
    dataset = {"schema_version": DATASET_SCHEMA, "kind": "qbot_lab.dataset", "platform": "qbot",
               "config": to_mapping(config), "classes": sorted({run.label for _, run in runs}), "per_class": None,
               "seed": None, "imported": {"manifest": manifest.path.name, "format": manifest.format},
               "versions": {"qbot_lab": __version__}, "runs": entries}

    def fill(folder: Path) -> None:
        (folder / RUNS).mkdir()
        for file, data in files.items():
            (folder / file).write_bytes(data)
        (folder / MANIFEST).write_bytes(json.dumps(dataset, indent=1, sort_keys=True).encode())

    _publish(out, fill)
    return dataset


def export_runs(runs: Sequence[tuple[str, Run]], out: Path, fmt: str, rate: float | None = 50.0,
                kinematics: Kinematics | None = None, progress: Callable[[int, int], None] | None = None) -> Path:
    """Write ``runs`` (name, run) as format ``fmt`` (:data:`EXPORT_FORMATS`) into a new folder ``out``, with the
    ``recordings.toml`` manifest that imports them back; encoders read ``rate`` times a second (None: once a
    sample). Returns the manifest's path."""
    if fmt not in EXPORT_FORMATS:
        raise RecordingError(f"unknown export format {fmt!r}; known: {', '.join(EXPORT_FORMATS)}")
    if not runs:
        raise RecordingError("no runs to export")
    out = _check_target(out)
    kinematics = kinematics or Kinematics()
    if any(run.meta.get("platform", "qbot") != "qbot" or "sample_time" not in run.meta.get("config", {}).get("sim", {})
           for _, run in runs):
        raise RecordingError("only runs of the QBot testbed (or imported ones) can be exported")
    sample_times = {float(run.meta["config"]["sim"]["sample_time"]) for _, run in runs}
    robots_counts = {run.robots for _, run in runs}
    if len(sample_times) != 1 or len(robots_counts) != 1:
        raise RecordingError("the runs to export must share one sample time and one platoon size")
    manifest_format, sample_time = EXPORT_FORMATS[fmt][0], sample_times.pop()
    recordings = [(name, from_run(run, kinematics, rate, start_ns=EPOCH_NS)) for name, run in runs]

    def fill(folder: Path) -> None:
        (folder / "runs").mkdir()
        entries, robots, reference = [], None, None
        for i, (name, recording) in enumerate(recordings):
            if fmt.startswith("ros"):
                from qbot_lab.recordings.ros import write_bag

                version = "ros1" if fmt == "ros1" else "ros2"
                path = f"runs/{name}.bag" if fmt == "ros1" else f"runs/{name}"
                written = write_bag(recording, folder / path, version, "sqlite3" if fmt == "ros2-sqlite" else "mcap")
                robots, reference = written["robots"], written["reference"]
            elif fmt.startswith("quarc"):
                from qbot_lab.recordings.quarc import write_log

                path = f"runs/{name}"
                robots = write_log(recording, folder / path, fmt)
            else:
                from qbot_lab.recordings.plain_csv import write_csv

                path = f"runs/{name}.csv"
                robots = write_csv(recording, folder / path)
            entry = {"path": path, "name": name}
            if recording.label not in ("", None):
                entry["label"] = recording.label
                entry.update({k: recording.fault[k] for k in ("robot", "link", "onset") if k in recording.fault})
            entries.append(entry)
            if progress:
                progress(i + 1, len(recordings))
        text = manifest_text(manifest_format, robots, entries, kinematics, sample_time, reference)
        (folder / "recordings.toml").write_text(text, encoding="utf-8")

    _publish(out, fill)
    return out / "recordings.toml"
