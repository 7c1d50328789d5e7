"""QUARC logs: MAT files (v4 or v5, from a To Host File or To File block) and CSV files (from a File Write
block), one per robot, each a matrix whose first row is the model's time and whose other rows are the wired
signals, one column per step.

On a QBot 2e the HIL card's encoder channels are 2 (right wheel) and 3 (left wheel), 2578 counts per wheel turn;
the base's time stamp is other channel 12000 and the z-axis gyro other channel 3002 (QBot 2e user manual). Which
row is which is the manifest's ``rows`` (default :data:`DEFAULT_ROWS`: time, channel 2, channel 3, channel 12000,
channel 3002). Read with scipy (MAT v7.3 is HDF5, which it does not read: save with ``-v7``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.recordings.recording import Recording, RecordingError
from qbot_lab.recordings.tables import COLUMNS, robot_from_columns, robot_to_columns

__all__ = ["DEFAULT_ROWS", "read_log", "write_log", "read_quarc"]

#: The rows of a QBot 2e log as the usual model wires them: time, encoder 2 (right), encoder 3 (left), the
#: time stamp (channel 12000, s) and the z gyro (rad/s).
DEFAULT_ROWS = ("time", "right", "left", "stamp", "gyro")
MAT, CSV = "quarc-mat", "quarc-csv"


def read_log(path: Path, kind: str, variable: str, rows: list[str]) -> dict[str, np.ndarray]:
    """The named rows of one robot's log, as columns."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"QUARC log {path} is missing")
    try:
        if kind == MAT:
            from scipy.io import loadmat

            contents = loadmat(path)
            if variable not in contents:
                names = [k for k in contents if not k.startswith("__")]
                raise RecordingError(f"MAT file {path} has no variable {variable!r} (it has: {', '.join(names)})")
            matrix = np.asarray(contents[variable], dtype=np.float64)
        else:
            matrix = np.loadtxt(path, delimiter=",", dtype=np.float64, ndmin=2)
    except RecordingError:
        raise
    except NotImplementedError:
        raise RecordingError(f"MAT file {path} is MAT v7.3 (HDF5): save it with -v7 or -v4") from None
    except Exception as exc:  # scipy's and numpy's readers: a truncated or corrupt file
        raise RecordingError(f"QUARC log {path} cannot be read: {exc}") from None
    if matrix.ndim != 2 or matrix.shape[0] < len(rows):
        have = matrix.shape[0] if matrix.ndim == 2 else 0
        raise RecordingError(f"QUARC log {path} has {have} rows; the manifest names {len(rows)} "
                             f"({', '.join(rows)}): a channel is missing")
    return {name: matrix[i] for i, name in enumerate(rows) if name != "-"}


def read_quarc(folder: Path, kind: str, robots: list[dict[str, Any]]) -> Recording:
    """The recording in a run's folder of QUARC logs, one per manifest robot (``file``, ``variable``, ``rows``,
    ``counter_modulus``, ``stamp_unit``, ``stamp_modulus``, ``clock_offset``)."""
    recorded = []
    for robot in robots:
        path = Path(folder) / robot["file"]
        columns = read_log(path, kind, robot.get("variable", "data"), list(robot.get("rows", DEFAULT_ROWS)))
        if "time" in columns:
            columns["time"] = columns["time"] + float(robot.get("clock_offset", 0.0))
        recorded.append(robot_from_columns(robot["name"], columns, robot.get("counter_modulus"),
                                           float(robot.get("stamp_unit", 1.0)), robot.get("stamp_modulus"),
                                           f"QUARC log {path}"))
    return Recording(robots=tuple(r for r, _ in recorded), reference=recorded[0][1],
                     source={"format": kind, "file": Path(folder).name})


def write_log(recording: Recording, folder: Path, kind: str) -> list[dict[str, Any]]:
    """Write one log per robot into ``folder`` (created), every robot's time from the first reading of all;
    returns the manifest's robot entries."""
    folder.mkdir(parents=True, exist_ok=True)
    origin = min(int(r.encoders.time_ns[0]) for r in recording.robots)
    entries = []
    for i, robot in enumerate(recording.robots):
        columns = robot_to_columns(robot, origin, recording.reference if i == 0 else None)
        rows = [c for c in COLUMNS if c in columns]
        matrix = np.stack([columns[c] for c in rows])
        file = f"{robot.name}.{'mat' if kind == MAT else 'csv'}"
        if kind == MAT:
            from scipy.io import savemat

            savemat(folder / file, {"data": matrix}, format="5", do_compression=True)
        else:
            np.savetxt(folder / file, matrix, delimiter=",", fmt="%.17g")
        entries.append({"name": robot.name, "file": file, "rows": rows, **({"variable": "data"} if kind == MAT else {}),
                        **({"counter_modulus": robot.encoders.modulus} if robot.encoders.modulus else {})})
    return entries
