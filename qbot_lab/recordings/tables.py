"""A robot's recording as named columns of logger steps: the shape of a QUARC log (one row per signal, one column
per step) and of this project's plain CSV (one row per step).

Columns: ``time`` (s, required), ``left`` and ``right`` (encoder counts, required), and optionally ``stamp`` (the
base's hardware time stamp, s unless the manifest says otherwise), ``gyro`` (z rate, rad/s), ``seq`` and ``speed``
(the V2V message the robot holds at that step: the sender's sample index, -1 before the first, and its speed in
m/s), ``x``, ``y``, ``heading`` (odometry, m and rad), and in the leader's log ``reference`` (the speed the platoon
was asked for, m/s).
"""

from __future__ import annotations

import numpy as np

from qbot_lab.recordings.recording import (NS, Encoders, Messages, RecordingError, RobotRecording, Series,
                                           hardware_times, held_at, values_at)

__all__ = ["COLUMNS", "REQUIRED", "robot_from_columns", "robot_to_columns"]

#: Every column a robot's table may hold, in the order the exporters write them.
COLUMNS = ("time", "right", "left", "stamp", "gyro", "seq", "speed", "x", "y", "heading", "reference")
REQUIRED = ("time", "left", "right")


def robot_from_columns(name: str, columns: dict[str, np.ndarray], counter_modulus: int | None, stamp_unit: float,
                       stamp_modulus: float | None, what: str) -> tuple[RobotRecording, Series | None]:
    """The robot's streams from its columns (``stamp`` in units of ``stamp_unit`` s, wrapping at
    ``stamp_modulus`` units if it does; when present, its times are the hardware stamps aligned to the logger's
    time), and the reference if it logged one."""
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        raise RecordingError(f"{what} lacks the {', '.join(missing)} channel(s)")
    for column, values in columns.items():
        if not np.all(np.isfinite(values)) and column in REQUIRED + ("stamp",):
            raise RecordingError(f"{what}: channel {column} holds non-finite values")
    time_ns = np.rint(np.asarray(columns["time"], dtype=np.float64) * NS).astype(np.int64)
    clock = "model"
    if "stamp" in columns:
        stamps = np.rint(np.asarray(columns["stamp"], dtype=np.float64) * stamp_unit * NS).astype(np.int64)
        modulus = int(round(stamp_modulus * stamp_unit * NS)) if stamp_modulus else 2**62
        time_ns = hardware_times(time_ns, stamps, modulus, 1, what)
        clock = "hardware"
    encoders = Encoders(time_ns=time_ns, left=np.rint(columns["left"]).astype(np.int64),
                        right=np.rint(columns["right"]).astype(np.int64), modulus=counter_modulus, clock=clock)
    gyro = Series(time_ns, np.asarray(columns["gyro"], dtype=np.float64)) if "gyro" in columns else None
    held = None
    if "seq" in columns and "speed" in columns:
        seq, speed = np.asarray(columns["seq"], dtype=np.float64), np.asarray(columns["speed"], dtype=np.float64)
        valid = np.isfinite(seq) & (seq >= 0) & np.isfinite(speed)
        seq_i = np.where(valid, seq, -1).astype(np.int64)
        previous_seq = np.concatenate([[-1], seq_i[:-1]])
        previous_speed = np.concatenate([[np.nan], speed[:-1]])
        arrived = valid & ((seq_i != previous_seq) | (speed != previous_speed))
        held = Messages(time_ns[arrived], seq_i[arrived], speed[arrived])
    pose = None
    if all(c in columns for c in ("x", "y", "heading")):
        pose = Series(time_ns, np.stack([columns["x"], columns["y"], columns["heading"]], axis=1).astype(np.float64))
    reference = Series(time_ns, np.asarray(columns["reference"], dtype=np.float64)) if "reference" in columns else None
    return RobotRecording(name=name, encoders=encoders, gyro=gyro, held=held, pose=pose), reference


def robot_to_columns(robot: RobotRecording, origin_ns: int, reference: Series | None = None) -> dict[str, np.ndarray]:
    """The robot's streams (and ``reference``, for the leader's log) as columns at its encoder readings (times in
    s from ``origin_ns``; the hardware stamp in s from the first reading), the other streams held or interpolated
    at those steps."""
    enc = robot.encoders
    steps = enc.time_ns
    columns = {"time": (steps - origin_ns) / NS, "right": enc.right.astype(np.float64),
               "left": enc.left.astype(np.float64), "stamp": (steps - steps[0]) / NS}
    if robot.gyro is not None:
        columns["gyro"] = values_at(steps, robot.gyro.time_ns, robot.gyro.values)
    if robot.held is not None:
        columns["seq"], columns["speed"] = held_at(robot.held, steps)
    if robot.pose is not None:
        heading = np.unwrap(robot.pose.values[:, 2])
        for k, column in enumerate(("x", "y")):
            columns[column] = values_at(steps, robot.pose.time_ns, robot.pose.values[:, k])
        columns["heading"] = np.angle(np.exp(1j * values_at(steps, robot.pose.time_ns, heading)))
    if reference is not None:  # the value sent last by each step (a sample-and-hold signal)
        index = np.maximum(np.searchsorted(reference.time_ns, steps, side="right") - 1, 0)
        columns["reference"] = np.asarray(reference.values, dtype=np.float64)[index]
    return columns
