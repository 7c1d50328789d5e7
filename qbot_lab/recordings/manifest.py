"""The import manifest (``recordings.toml``): which file or topic is which robot, the robots' order and kinematics,
and the runs with their labels if known.

Example (ROS 2 bags of three Kobuki-based robots)::

    format = "ros2"              # ros1, ros2 (SQLite3 or MCAP), quarc-mat, quarc-csv or csv
    sample_time = 0.1            # s, the model's (default 0.1)
    clock = "hardware"           # ROS: the base's time stamps aligned to receive times, or "receive"

    [kinematics]                 # defaults: the QBot 2e
    wheel_radius = 0.035
    track = 0.235
    counts_per_turn = 2578.33

    [[robots]]                   # platoon order, the leader first
    name = "qbot1"
    core = "/qbot1/sensors/core" # ROS: kobuki SensorState; QUARC: file = "qbot1.mat"
    imu = "/qbot1/sensors/imu_data"
    v2v = "/qbot1/v2v"

    [[runs]]
    path = "bags/run-001"        # relative to this file
    label = "fdi"                # optional, with link = 1 or robot = 2, and onset = 12.0 (s)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from qbot_lab.config import check_finite, check_non_negative, check_positive
from qbot_lab.recordings.recording import Kinematics, RecordingError
from qbot_lab.recordings.tables import COLUMNS
from qbot_lab.runs import UNLABELLED

__all__ = ["FORMATS", "ImportManifest", "read_manifest", "manifest_text"]

#: The formats ``qbot-lab import`` reads, and what each run's ``path`` is.
FORMATS = {"ros1": "a ROS 1 .bag file", "ros2": "a ROS 2 bag folder, .mcap or .db3 file",
           "quarc-mat": "a folder of QUARC MAT files, one per robot",
           "quarc-csv": "a folder of QUARC CSV files, one per robot", "csv": "a plain CSV file"}
_TOP = {"format", "sample_time", "spacing", "clock", "reference", "kinematics", "robots", "runs"}
_ROBOT = {
    "ros1": {"name", "core", "imu", "v2v", "odom", "counter_modulus"},
    "ros2": {"name", "core", "imu", "v2v", "odom", "counter_modulus"},
    "quarc-mat": {"name", "file", "variable", "rows", "counter_modulus", "stamp_unit", "stamp_modulus",
                  "clock_offset"},
    "quarc-csv": {"name", "file", "rows", "counter_modulus", "stamp_unit", "stamp_modulus", "clock_offset"},
    "csv": {"name", "counter_modulus", "stamp_unit", "stamp_modulus"},
}
_REQUIRED = {"ros1": ("core",), "ros2": ("core",), "quarc-mat": ("file",), "quarc-csv": ("file",), "csv": ()}
_RUN = {"path", "name", "label", "robot", "link", "onset"}


@dataclass(frozen=True)
class ImportManifest:
    """A parsed, checked manifest; paths of runs resolved against the manifest's folder."""

    path: Path
    format: str
    sample_time: float
    spacing: float
    clock: str
    reference: str | None
    kinematics: Kinematics
    robots: list[dict[str, Any]]
    runs: list[dict[str, Any]]


def _number(value: Any, what: str, check=check_positive) -> float:
    """``value`` as a float, after ``check`` (one of :mod:`qbot_lab.config`'s) refused anything else."""
    check(what, value)
    return float(value)


def _unknown(table: dict, allowed: set, what: str) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise RecordingError(f"{what}: unknown key {extra[0]!r} (known: {', '.join(sorted(allowed))})")


def read_manifest(path: Path) -> ImportManifest:
    """Read and check ``path``; any problem raises :class:`RecordingError` naming it."""
    import tomllib

    from qbot_lab.sim.faults import fault_names

    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"manifest {path} not found")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RecordingError(f"manifest {path} is not valid TOML: {exc}") from None
    what = f"manifest {path}"
    _unknown(data, _TOP, what)
    fmt = data.get("format")
    if fmt not in FORMATS:
        raise RecordingError(f"{what}: format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    sample_time = _number(data.get("sample_time", 0.1), f"{what}: sample_time")
    spacing = _number(data.get("spacing", 3.0), f"{what}: spacing")
    clock = data.get("clock", "hardware")
    if clock not in ("hardware", "receive"):
        raise RecordingError(f"{what}: clock must be 'hardware' or 'receive', got {clock!r}")
    kinematics = data.get("kinematics", {})
    if not isinstance(kinematics, dict):
        raise RecordingError(f"{what}: [kinematics] must be a table")
    _unknown(kinematics, {"wheel_radius", "track", "counts_per_turn", "max_wheel_speed"}, f"{what} [kinematics]")
    kinematics = Kinematics(**kinematics)
    robots = data.get("robots")
    if not isinstance(robots, list) or len(robots) < 2 or not all(isinstance(r, dict) for r in robots):
        raise RecordingError(f"{what}: [[robots]] must list the platoon's robots (at least 2), leader first")
    names = []
    for i, robot in enumerate(robots):
        label = f"{what}, robot {i + 1}"
        _unknown(robot, _ROBOT[fmt], label)
        if not isinstance(robot.get("name"), str) or not robot["name"] or "/" in robot["name"]:
            raise RecordingError(f"{label}: needs a name (no '/')")
        for key in _REQUIRED[fmt]:
            if not isinstance(robot.get(key), str):
                raise RecordingError(f"{label} ({robot['name']}): needs {key} (for format {fmt})")
        if "counter_modulus" in robot and (isinstance(robot["counter_modulus"], bool)
                                           or not isinstance(robot["counter_modulus"], int)
                                           or robot["counter_modulus"] < 2):
            raise RecordingError(f"{label}: counter_modulus must be an integer of at least 2")
        for key in ("stamp_unit", "stamp_modulus"):
            if key in robot:
                _number(robot[key], f"{label}: {key}")
        if "clock_offset" in robot:
            _number(robot["clock_offset"], f"{label}: clock_offset", check_finite)
        for key in ("core", "imu", "v2v", "odom", "file", "variable"):
            if key in robot and (not isinstance(robot[key], str) or not robot[key]):
                raise RecordingError(f"{label}: {key} must be a non-empty string")
        rows = robot.get("rows", [])
        if not isinstance(rows, list) or any(r not in (*COLUMNS, "-") for r in rows) or \
                len([r for r in rows if r != "-"]) != len({r for r in rows if r != "-"}):
            raise RecordingError(f"{label}: rows must name each row once, from {', '.join(COLUMNS)} "
                                 "('-' for a row to skip)")
        names.append(robot["name"])
    if len(set(names)) != len(names):
        raise RecordingError(f"{what}: robot names must be distinct, got {', '.join(names)}")
    runs = data.get("runs")
    if not isinstance(runs, list) or not runs or not all(isinstance(r, dict) for r in runs):
        raise RecordingError(f"{what}: [[runs]] must list at least one run (path = ...)")
    known = set(fault_names()) | {UNLABELLED}
    checked, seen = [], set()
    for i, run in enumerate(runs):
        label = f"{what}, run {i + 1}"
        _unknown(run, _RUN, label)
        if not isinstance(run.get("path"), str):
            raise RecordingError(f"{label}: needs path ({FORMATS[fmt]})")
        fault_label = run.get("label", UNLABELLED)
        if fault_label not in known:
            raise RecordingError(f"{label}: unknown label {fault_label!r}; known: {', '.join(sorted(known))}")
        fault = {"name": fault_label}
        for key, top in (("robot", len(robots)), ("link", len(robots) - 1)):
            if key in run:
                value = run[key]
                if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= top:
                    raise RecordingError(f"{label}: {key} must be 1..{top} for a platoon of {len(robots)} robots "
                                         f"(the manifest lists {', '.join(names)}), got {value!r}")
                fault[key] = value
        if "onset" in run:
            fault["onset"] = _number(run["onset"], f"{label}: onset", check_non_negative)
        name = run.get("name") or Path(run["path"]).stem or f"run-{i:05d}"
        if not isinstance(name, str) or "/" in name or name in seen:
            raise RecordingError(f"{label}: run names must be distinct file names, got {name!r}")
        seen.add(name)
        checked.append({"path": (path.parent / run["path"]), "name": name, "label": fault_label, "fault": fault})
    return ImportManifest(path=path, format=fmt, sample_time=sample_time, spacing=spacing, clock=clock,
                          reference=data.get("reference"), kinematics=kinematics, robots=robots, runs=checked)


def manifest_text(fmt: str, robots: list[dict[str, Any]], runs: list[dict[str, Any]], kinematics: Kinematics,
                  sample_time: float, reference: str | None = None) -> str:
    """A manifest's TOML (what ``qbot-lab export`` writes beside its files)."""
    import tomli_w

    data: dict[str, Any] = {"format": fmt, "sample_time": sample_time}
    if fmt in ("ros1", "ros2"):
        data["clock"] = "hardware"
        if reference:
            data["reference"] = reference
    data["kinematics"] = {"wheel_radius": kinematics.wheel_radius, "track": kinematics.track,
                          "counts_per_turn": kinematics.counts_per_turn}
    data["robots"] = robots
    data["runs"] = runs
    return tomli_w.dumps(data)
