"""This project's plain CSV: one file per run, one line per reading of one robot, any robots interleaved.

A header line names the columns: ``robot`` (its name, as in the manifest), ``time`` (s, the robot's clock),
``left`` and ``right`` (encoder counts), and optionally ``stamp``, ``gyro``, ``seq``, ``speed``, ``x``, ``y``,
``heading``, ``reference`` as :mod:`qbot_lab.recordings.tables` describes them; an empty cell is a value not
recorded. It is what
a lab writes from its own logger when it has neither QUARC nor ROS.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab.recordings.recording import Recording, RecordingError
from qbot_lab.recordings.tables import COLUMNS, robot_from_columns, robot_to_columns

__all__ = ["read_csv", "write_csv"]


def read_csv(path: Path, robots: list[dict[str, Any]]) -> Recording:
    """The recording in one plain CSV file, robots in the manifest's order."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"CSV file {path} is missing")
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            header = reader.fieldnames or []
            lines = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise RecordingError(f"CSV file {path} cannot be read: {exc}") from None
    unknown = [c for c in header if c not in (*COLUMNS, "robot")]
    if "robot" not in header or unknown:
        raise RecordingError(f"CSV file {path}: the header must name robot, time, left, right and optional "
                             f"{', '.join(COLUMNS[3:])}; it has {', '.join(header) or 'nothing'}")
    names = {r["name"] for r in robots}
    strays = sorted({line["robot"] for line in lines} - names)
    if strays:
        raise RecordingError(f"CSV file {path} holds readings of robot {strays[0]}, which the manifest does not list")
    recorded = []
    for robot in robots:
        mine = [line for line in lines if line["robot"] == robot["name"]]
        if not mine:
            raise RecordingError(f"CSV file {path} holds no readings of robot {robot['name']}")
        columns = {}
        for column in header:
            if column == "robot":
                continue
            try:
                values = np.array([float(line[column]) if line[column] not in ("", None) else np.nan for line in mine])
            except ValueError as exc:
                raise RecordingError(f"CSV file {path}: column {column} holds a value that is not a number "
                                     f"({exc})") from None
            if not np.all(np.isnan(values)):
                columns[column] = values
        recorded.append(robot_from_columns(robot["name"], columns, robot.get("counter_modulus"),
                                           float(robot.get("stamp_unit", 1.0)), robot.get("stamp_modulus"),
                                           f"CSV file {path}, robot {robot['name']}"))
    return Recording(robots=tuple(r for r, _ in recorded), reference=recorded[0][1],
                     source={"format": "csv", "file": path.name})


def csv_bytes(recording: Recording) -> bytes:
    """The plain CSV of ``recording``, readings ordered by time (robots in platoon order at equal times)."""
    origin = min(int(r.encoders.time_ns[0]) for r in recording.robots)
    tables = [(robot.name, robot_to_columns(robot, origin, recording.reference if i == 0 else None))
              for i, robot in enumerate(recording.robots)]
    header = ["robot"] + [c for c in COLUMNS if any(c in columns for _, columns in tables)]
    rows = []
    for order, (name, columns) in enumerate(tables):
        for k in range(len(columns["time"])):
            cells = [name] + [repr(float(columns[c][k])) if c in columns else "" for c in header[1:]]
            rows.append((columns["time"][k], order, cells))
    rows.sort(key=lambda row: (row[0], row[1]))
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(cells for _, _, cells in rows)
    return buffer.getvalue().encode()


def write_csv(recording: Recording, path: Path) -> list[dict[str, Any]]:
    """Write ``recording`` as a plain CSV file; returns the manifest's robot entries."""
    Path(path).write_bytes(csv_bytes(recording))
    return [{"name": r.name, **({"counter_modulus": r.encoders.modulus} if r.encoders.modulus else {})}
            for r in recording.robots]
