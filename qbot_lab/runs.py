"""The Run record: one simulated run's signals and metadata, saved atomically as ``.npz``."""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import RunFileError

__all__ = ["fault_member", "UNLABELLED", "SCHEMA_VERSION", "Run", "run_bytes", "save_run", "load_run", "write_bytes",
           "atomic_write", "check_writable", "current_umask"]

#: Version of the run-file layout; a file with another version is refused on load.
SCHEMA_VERSION = 1
#: The label of a run recorded without one (an imported recording; ``qbot-lab classify`` decides it).
UNLABELLED = "unlabelled"


@dataclass(frozen=True)
class Run:
    """One run of the platoon, sampled every ``meta["config"]["sim"]["sample_time"]`` s.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times in s.
    v : ndarray, shape (R, N)
        Measured forward speed of each robot (from its wheel encoders) in m/s.
    yaw_rate : ndarray, shape (R, N)
        Measured turn rate of each robot (from its wheel encoders) in rad/s.
    v_ref : ndarray, shape (N,)
        qbot1's desired speed (the reference) in m/s.
    v_des : ndarray, shape (R, N)
        The desired speed each robot's controller used over the following sample, in m/s.
    pose : ndarray, shape (R, N, 3)
        True planar pose of each robot (x in m, y in m, heading in rad), for replay and figures.
    msg_seq : ndarray, shape (R - 1, N)
        Sequence number (sample index) of the V2V message each follower holds at each sample; -1 before the
        first arrives.
    label : str
        The fault class (``"none"`` for a healthy run, :data:`UNLABELLED` for a recording nobody labelled).
    meta : dict
        Configuration, seed, drawn fault parameters, model digest and package versions.
    gyro : ndarray, shape (R, N), optional
        Each robot's gyro yaw rate in rad/s (the QBot testbed records it; ideal in the design tier).
    depth : ndarray, shape (R, N), optional
        Each robot's forward depth reading in m, NaN where nothing lay in the sensor's range (with the range
        sensor on).
    """

    t: np.ndarray
    v: np.ndarray
    yaw_rate: np.ndarray
    v_ref: np.ndarray
    v_des: np.ndarray
    pose: np.ndarray
    msg_seq: np.ndarray
    label: str
    meta: dict[str, Any]
    gyro: np.ndarray | None = None
    depth: np.ndarray | None = None

    @property
    def robots(self) -> int:
        """Number of robots."""
        return self.v.shape[0]

    @property
    def samples(self) -> int:
        """Number of samples N."""
        return self.t.shape[0]


_ARRAYS = ("t", "v", "yaw_rate", "v_ref", "v_des", "pose", "msg_seq")
#: Arrays a run may carry, each (R, N); ``depth`` may hold NaN (no reading).
_OPTIONAL = ("gyro", "depth")


def fault_member(fault: dict) -> int | None:
    """The member (robot or vehicle, 1-based) whose signals a run's fault enters, from its drawn parameters
    (``run.meta["fault"]``): the faulty robot or vehicle, or a faulty link's receiver; None for a healthy or
    switching run."""
    if "robot" in fault:
        return int(fault["robot"])
    if "link" in fault:  # link l carries member l's speed to member l + 1
        return int(fault["link"]) + 1
    if "vehicle" in fault:  # the CAV platoon records the vehicle a fault enters
        return int(fault["vehicle"])
    return None


def _shapes(robots: int, samples: int) -> dict[str, tuple[int, ...]]:
    return {
        "t": (samples,),
        "v": (robots, samples),
        "yaw_rate": (robots, samples),
        "v_ref": (samples,),
        "v_des": (robots, samples),
        "pose": (robots, samples, 3),
        "msg_seq": (robots - 1, samples),
    }


def check_writable(path: Path) -> Path:
    """Fail early, before any work, if ``path`` cannot be written (its folder is missing or read-only)."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise RunFileError(f"output {path} is a folder, not a file")
    if not folder.is_dir():
        raise RunFileError(f"output folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise RunFileError(f"output folder {folder} is not writable")
    return path


def current_umask() -> int:
    """The process's file-mode creation mask (read without changing it for longer than the call)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: Path, write) -> None:
    """Call ``write(file_object)`` on a temporary file beside ``path``, then rename it into place.

    A reader never sees a half-written file, and a failure leaves any earlier file untouched.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~current_umask())  # mkstemp makes 0600; a result file gets the usual permissions
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def run_bytes(run: Run) -> bytes:
    """The ``.npz`` file contents of ``run`` (compressed). The same run gives the same bytes."""
    meta = dict(run.meta, schema_version=SCHEMA_VERSION)
    arrays = {name: np.ascontiguousarray(getattr(run, name), dtype=np.float64) for name in _ARRAYS}
    for name in _OPTIONAL:
        if getattr(run, name) is not None:
            arrays[name] = np.ascontiguousarray(getattr(run, name), dtype=np.float64)
    arrays["label"] = np.array(run.label)
    arrays["meta"] = np.array(json.dumps(meta, sort_keys=True))
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically; a failure is a :class:`RunFileError` naming the file."""
    try:
        atomic_write(path, lambda handle: handle.write(data))
    except OSError as exc:
        raise RunFileError(f"cannot write {path}: {exc.strerror or exc}") from None


def save_run(run: Run, path: Path) -> None:
    """Write ``run`` to ``path`` (``.npz``), atomically."""
    write_bytes(path, run_bytes(run))


def load_run(path: Path) -> Run:
    """Read and validate a run file; any problem raises :class:`RunFileError` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise RunFileError(f"run file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            contents = {name: data[name] for name in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise RunFileError(f"run file {path} is corrupt or truncated ({exc})") from None
    missing = [name for name in (*_ARRAYS, "label", "meta") if name not in contents]
    if missing:
        raise RunFileError(f"run file {path} lacks {', '.join(missing)}")
    try:
        meta = json.loads(str(contents["meta"]))
    except json.JSONDecodeError:
        raise RunFileError(f"run file {path} has unreadable metadata") from None
    version = meta.get("schema_version") if isinstance(meta, dict) else None
    if version != SCHEMA_VERSION:
        raise RunFileError(f"run file {path} has schema version {version!r}; this qbot_lab reads {SCHEMA_VERSION}")
    robots, samples = contents["v"].shape if contents["v"].ndim == 2 else (0, 0)
    shapes = _shapes(robots, samples)
    shapes.update({name: (robots, samples) for name in _OPTIONAL if name in contents})
    for name, shape in shapes.items():
        if contents[name].shape != shape or robots == 0:
            raise RunFileError(f"run file {path}: {name} has shape {contents[name].shape}, expected {shape}")
        values = contents[name]
        if not np.all(np.isfinite(values) | (np.isnan(values) if name == "depth" else False)):
            raise RunFileError(f"run file {path}: {name} holds non-finite values")
    return Run(**{name: contents[name] for name in _ARRAYS}, label=str(contents["label"]), meta=meta,
               **{name: contents.get(name) for name in _OPTIONAL})
