"""Labelled datasets of runs: planned from one seed, generated in parallel chunks, resumable, checksummed.

Layout of a dataset folder::

    DIR/manifest.json        schema version, configuration, one entry per run (file, label, seed, fault, sha256)
    DIR/runs/<label>-<i>.npz  the run files

While it is being made, ``DIR/.plan.json`` holds what was asked for and ``DIR/.progress.jsonl`` one line per
finished run; run files are written atomically, so a killed generation loses at most the runs in flight, and
the same command finishes it. Workers only simulate; this process alone writes files, so an executor on other
machines needs no shared disk.
"""

from __future__ import annotations

import hashlib
import json
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab import __version__
from qbot_lab.config import to_mapping
from qbot_lab.data.platforms import config_from_mapping, fault_classes, get_platform, platform_of, simulator
from qbot_lab.folders import claim_folder, read_json
from qbot_lab.errors import ConfigError, QbotLabError, RunFileError
from qbot_lab.runs import Run, load_run, write_bytes
from qbot_lab.sim.config import ExperimentConfig

__all__ = ["DEFAULT_CLASSES", "DatasetSpec", "Dataset", "generate", "run_seed", "DatasetError"]

DATASET_SCHEMA = 1
MANIFEST = "manifest.json"
PLAN = ".plan.json"
PROGRESS = ".progress.jsonl"
RUNS = "runs"
#: The paper's three fault classes.
DEFAULT_CLASSES = ("motor", "fdi", "delay")


class DatasetError(QbotLabError):
    """A dataset folder that cannot be used as asked."""


def run_seed(dataset_seed: int, label: str | int, index: int) -> int:
    """The seed of run ``index`` of class ``label``: independent of workers, chunks, order and of which other
    classes the dataset holds (so datasets of different classes never share a run)."""
    key = zlib.crc32(label.encode()) if isinstance(label, str) else int(label)
    state = np.random.SeedSequence([dataset_seed, key, index]).generate_state(2, dtype=np.uint32)
    return int(state[0]) << 31 | int(state[1]) >> 1


@dataclass(frozen=True)
class PlannedRun:
    """One run of a dataset: where it goes, its class and its seed."""

    file: str
    label: str
    seed: int


@dataclass(frozen=True)
class DatasetSpec:
    """What a dataset is: a configuration (the testbed's, or the CAV platoon's), the classes, runs per class and
    the dataset seed."""

    config: ExperimentConfig
    classes: tuple[str, ...] = DEFAULT_CLASSES
    per_class: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.per_class, bool) or not isinstance(self.per_class, int) or self.per_class < 1:
            raise ConfigError(f"--per-class must be at least 1, got {self.per_class!r}")
        if not self.classes or len(set(self.classes)) != len(self.classes):
            raise ConfigError(f"classes must be distinct and at least one, got {list(self.classes)}")
        known = fault_classes(self.platform)
        for label in self.classes:
            if label not in known:
                raise ConfigError(f"unknown fault {label!r}; known: {', '.join(known)}")
            self.config_for(label)  # every class's configuration must be valid before any work starts
        get_platform(self.platform).check(self.config)

    @property
    def platform(self) -> str:
        """``"qbot"`` or ``"cav"``: which simulator makes the runs."""
        return platform_of(self.config)

    def config_for(self, label: str) -> ExperimentConfig:
        """The configuration of a run of class ``label``."""
        return self.config.replace(fault={"name": label})

    def plan(self) -> list[PlannedRun]:
        """Every run, in manifest order (class by class)."""
        return [
            PlannedRun(file=f"{RUNS}/{label}-{i:05d}.npz", label=label, seed=run_seed(self.seed, label, i))
            for label in self.classes
            for i in range(self.per_class)
        ]

    def to_json(self) -> dict[str, Any]:
        """The spec as JSON values (what a manifest records and a resume compares)."""
        return {"platform": self.platform, "config": to_mapping(self.config), "classes": list(self.classes),
                "per_class": self.per_class, "seed": self.seed}


def _simulate_chunk(task: tuple[str, dict, str, list[int]]) -> list[tuple[int, dict, bytes]]:
    """Worker side: simulate one chunk of same-class runs; return (seed, fault parameters, file bytes) each."""
    from qbot_lab.runs import run_bytes

    platform, config, label, seeds = task
    runs = simulator(platform)(config_from_mapping(config, platform), seeds)
    return [(seed, run.meta["fault"], run_bytes(run)) for seed, run in zip(seeds, runs)]


def _chunks(planned: Sequence[PlannedRun], spec: DatasetSpec, size: int) -> list[tuple[str, dict, str, list[int]]]:
    """Same-class chunks of at most ``size`` runs, classes interleaved so progress is even."""
    per_label = {label: [p for p in planned if p.label == label] for label in spec.classes}
    batches = {label: [runs[i : i + size] for i in range(0, len(runs), size)] for label, runs in per_label.items()}
    tasks = []
    for round_ in range(max((len(b) for b in batches.values()), default=0)):
        for label in spec.classes:
            if round_ < len(batches[label]):
                config = to_mapping(spec.config_for(label))
                tasks.append((spec.platform, config, label, [p.seed for p in batches[label][round_]]))
    return tasks


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _finished(out: Path) -> dict[str, dict]:
    """Runs recorded in the progress log whose files are present and intact (a torn last line is ignored)."""
    done: dict[str, dict] = {}
    path = out / PROGRESS
    if not path.exists():
        return done
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            entry = json.loads(line)
            file = out / entry["file"]
            if file.is_file() and _sha256(file.read_bytes()) == entry["sha256"]:
                done[entry["file"]] = entry
        except (json.JSONDecodeError, KeyError, TypeError):
            continue
    return done


def _reuse(source: Path, out: Path, spec: DatasetSpec) -> None:
    """Link ``source``'s files into ``out`` (via a sibling folder renamed into place) where ``source`` is a
    finished dataset of ``spec`` and ``out`` is empty or absent."""
    import os
    import shutil

    if (out.exists() and any(out.iterdir())) or not (source / MANIFEST).is_file():
        return
    try:
        if not _holds(source, spec.to_json()):
            return
    except DatasetError:
        return

    def link(src, dst):
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)

    staging = out.with_name(f".{out.name}.reuse")
    shutil.rmtree(staging, ignore_errors=True)
    shutil.copytree(source, staging, copy_function=link)
    if out.exists():
        out.rmdir()
    staging.rename(out)


def _holds(folder: Path, wanted: dict) -> bool:
    """Whether the finished dataset in ``folder`` (its manifest) is the one ``wanted`` (a spec's JSON)."""
    # manifests written before there were platforms were the QBot's
    manifest = {"platform": "qbot", **read_json(folder / MANIFEST, DatasetError)}
    return {k: manifest.get(k) for k in wanted} == wanted


def _prepare(out: Path, spec: DatasetSpec) -> bool:
    """Check ``out`` can hold this dataset; returns True when it is already complete."""
    wanted = spec.to_json()
    if (out / MANIFEST).exists():
        if not _holds(out, wanted):
            raise DatasetError(f"{out} holds a different dataset (another configuration, classes, size or seed); "
                               "choose another --out")
        return True
    claim_folder(out, PLAN, wanted, "dataset", DatasetError, key=None,
                 differs="an unfinished one with another configuration, classes, size or seed")
    return False


def generate(
    out: Path,
    spec: DatasetSpec,
    executor=None,
    *,
    chunk_size: int = 32,
    progress: Callable[[int, int], None] | None = None,
    reuse: Path | None = None,
) -> Path:
    """Make (or finish) the dataset ``spec`` in folder ``out``; returns the manifest's path.

    ``executor`` runs the chunks (:func:`~qbot_lab.data.executors.make_executor`; default: this process);
    ``progress(done, total)`` is called at the start and after every chunk. ``reuse``: a finished dataset of the
    same ``spec`` elsewhere, whose files are hard-linked (copied across file systems) into an empty or absent
    ``out`` instead of simulated again (ignored where it holds no such dataset).
    """
    if executor is None:
        from qbot_lab.data.executors import make_executor

        executor = make_executor("process", 1)
    out = Path(out)
    if reuse is not None:
        _reuse(Path(reuse), out, spec)
    if _prepare(out, spec):
        dataset = Dataset(out)
        dataset.verify()
        if progress:
            progress(len(dataset), len(dataset))
        return out / MANIFEST
    (out / RUNS).mkdir(parents=True, exist_ok=True)
    write_bytes(out / PLAN, json.dumps(spec.to_json(), sort_keys=True).encode())
    for stale in (out / RUNS).glob(".*.tmp"):
        stale.unlink()
    planned = spec.plan()
    done = _finished(out)
    by_seed = {(p.label, p.seed): p for p in planned}
    if progress:
        progress(len(done), len(planned))
    todo = [p for p in planned if p.file not in done]
    with open(out / PROGRESS, "a", encoding="utf-8") as log, executor:
        for results in executor.map_unordered(_simulate_chunk, _chunks(todo, spec, chunk_size)):
            for seed, fault, data in results:
                entry = by_seed[(fault["name"], seed)]
                write_bytes(out / entry.file, data)
                record = {"file": entry.file, "label": entry.label, "seed": seed, "fault": fault,
                          "sha256": _sha256(data)}
                log.write(json.dumps(record, sort_keys=True) + "\n")
                done[entry.file] = record
            log.flush()
            if progress:
                progress(len(done), len(planned))
    manifest = {
        "schema_version": DATASET_SCHEMA,
        "kind": "qbot_lab.dataset",
        **spec.to_json(),
        "versions": {"qbot_lab": __version__},
        "runs": [done[p.file] for p in planned],
    }
    write_bytes(out / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True).encode())
    (out / PROGRESS).unlink()
    (out / PLAN).unlink()
    return out / MANIFEST


class Dataset:
    """A finished dataset folder: its manifest, and its runs loaded with their checksums checked."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        path = self.folder / MANIFEST
        if not path.is_file():
            raise DatasetError(f"{self.folder} has no {MANIFEST} (not a dataset, or not finished: run the same "
                               "'qbot-lab dataset' command again to finish it)")
        self.manifest = read_json(path, DatasetError)
        if not isinstance(self.manifest, dict) or self.manifest.get("schema_version") != DATASET_SCHEMA:
            raise DatasetError(f"{path} is not a qbot_lab dataset manifest of schema version {DATASET_SCHEMA}")
        try:
            self.entries: list[dict] = list(self.manifest["runs"])
            self.platform = self.manifest.get("platform", "qbot")
            self.config = config_from_mapping(self.manifest["config"], self.platform)
            for entry in self.entries:
                entry["file"], entry["label"], entry["sha256"]
        except (KeyError, TypeError) as exc:
            raise DatasetError(f"{path} is malformed: missing {exc}") from None

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def labels(self) -> list[str]:
        """The class of every run, in manifest order."""
        return [entry["label"] for entry in self.entries]

    def run(self, index: int) -> Run:
        """Run ``index``, after checking its file against the manifest's checksum."""
        entry = self.entries[index]
        path = self.folder / entry["file"]
        if not path.is_file():
            raise RunFileError(f"run file {path} is missing")
        if _sha256(path.read_bytes()) != entry["sha256"]:
            raise RunFileError(f"run file {path} does not match its checksum in the manifest (edited or truncated)")
        return load_run(path)

    def __iter__(self) -> Iterator[Run]:
        return (self.run(i) for i in range(len(self)))

    def verify(self) -> None:
        """Check every run file against its checksum; raises naming the first bad one."""
        for entry in self.entries:
            path = self.folder / entry["file"]
            if not path.is_file() or _sha256(path.read_bytes()) != entry["sha256"]:
                raise RunFileError(f"run file {path} is missing or does not match its checksum in the manifest")
