"""A platoon run as robots record it, and its conversion to and from :class:`~qbot_lab.runs.Run` records.

Each robot records on its own clock: wheel encoder counters (which wrap: the Kobuki's are uint16), a gyro, and the
V2V messages it follows as they arrive. :func:`to_run` undoes the wraps, puts every stream on one grid of the
sample time and computes what the testbed's robots compute at each sample (:func:`~qbot_lab.sim.kernels.
sample_measurement`: the speed from the counts' change over the last sample), so a run exported and imported back
has the same bits. :func:`from_run` goes the other way, for the exporters. Times are int64 nanoseconds, so no clock
of any length loses precision.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qbot_lab.config import check_positive
from qbot_lab.errors import QbotLabError
from qbot_lab.runs import UNLABELLED, Run, fault_member
from qbot_lab.sim.control import COUNTS_PER_WHEEL_TURN

__all__ = ["NS", "RecordingError", "Kinematics", "Encoders", "Series", "Messages", "RobotRecording",
           "Recording", "hardware_times", "check_increasing", "values_at", "held_at", "to_run", "from_run"]

#: Nanoseconds per second.
NS = 1_000_000_000


class RecordingError(QbotLabError):
    """A recording that cannot be read or turned into a run; the message names the file and the problem."""


@dataclass(frozen=True)
class Kinematics:
    """What turns a robot's encoder counts into speeds: wheel radius (m), track (m), counts per wheel turn, and the
    largest rim speed (m/s) a wheel can reach, beyond which a counter step is a glitch. Defaults: the QBot 2e
    (Kobuki base) as the testbed models it: 35 mm wheels (Kobuki ``conversions.rst``), Quanser's 235 mm track,
    52 x 6545/132 counts per turn."""

    wheel_radius: float = 0.035
    track: float = 0.235
    counts_per_turn: float = COUNTS_PER_WHEEL_TURN
    max_wheel_speed: float = 2.0

    def __post_init__(self) -> None:
        for name in ("wheel_radius", "track", "counts_per_turn", "max_wheel_speed"):
            check_positive(f"kinematics.{name}", getattr(self, name))

    @property
    def rad_per_count(self) -> float:
        """Wheel turn per count in rad (the expression the testbed's encoders use, so the bits agree)."""
        return 2.0 * np.pi / self.counts_per_turn

    def max_step(self, interval_ns: np.ndarray) -> np.ndarray:
        """The most counts a wheel can turn in each ``interval_ns``, plus one for the quantisation."""
        turns = self.max_wheel_speed * (np.asarray(interval_ns) / NS) / self.wheel_radius / self.rad_per_count
        return np.ceil(turns).astype(np.int64) + 1


@dataclass(frozen=True)
class Encoders:
    """A robot's wheel encoder readings: times (int64 ns on the platoon's common clock), the raw counter values
    (int64), the counters' wrap (``modulus`` counts; None: they do not wrap) and where the times came from
    (``clock``: ``"hardware"`` stamps aligned to receive times, ``"receive"`` times, or a logger's ``"model"``
    time)."""

    time_ns: np.ndarray
    left: np.ndarray
    right: np.ndarray
    modulus: int | None = None
    clock: str = "receive"


@dataclass(frozen=True)
class Series:
    """Samples of a signal: times (int64 ns) and values, shape (n,) or (n, k)."""

    time_ns: np.ndarray
    values: np.ndarray


@dataclass(frozen=True)
class Messages:
    """The V2V messages a robot follows, as they arrive: arrival times (int64 ns), the sender's sequence numbers
    (its sample index) and the speeds they carry (m/s)."""

    time_ns: np.ndarray
    seq: np.ndarray
    speed: np.ndarray


@dataclass(frozen=True)
class RobotRecording:
    """One robot's streams; ``held`` is what it follows (qbot1: the reference as received; a follower: its
    predecessor's messages), ``pose`` its odometry (x, y in m, heading in rad)."""

    name: str
    encoders: Encoders
    gyro: Series | None = None
    held: Messages | None = None
    pose: Series | None = None


@dataclass(frozen=True)
class Recording:
    """A platoon run as recorded: the robots in platoon order, the reference the leader was sent (if logged),
    the label and fault (if known) and where it came from (``source``, kept in the run's metadata)."""

    robots: tuple[RobotRecording, ...]
    label: str = UNLABELLED
    fault: dict[str, Any] = field(default_factory=dict)
    source: dict[str, Any] = field(default_factory=dict)
    reference: Series | None = None


def check_increasing(time_ns: np.ndarray, what: str) -> None:
    """Raise naming ``what`` where a stream's times repeat or go backwards."""
    step = np.diff(time_ns)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        kind = "repeats" if step[bad[0]] == 0 else f"goes backwards by {-step[bad[0]] / 1e6:.3f} ms"
        raise RecordingError(f"{what}: time {kind} at reading {i} (t = {(time_ns[i] - time_ns[0]) / NS:.3f} s)")


def hardware_times(receive_ns: np.ndarray, stamps: np.ndarray, modulus: int, unit_ns: int,
                   what: str = "recording") -> np.ndarray:
    """A robot's hardware stamps (``stamps`` in units of ``unit_ns``, wrapping at ``modulus``) on the common
    clock: unwrapped, then shifted by the least receive delay seen (the message that came fastest is taken as
    sent and received at once; what is left of the transport's delay is the same for every reading). Receive
    times must increase, and the stamps must advance with them (within 1 s): a stamp that went backwards reads as
    a jump of nearly a whole wrap."""
    receive_ns = np.asarray(receive_ns, dtype=np.int64)
    check_increasing(receive_ns, what)
    step = np.diff(np.asarray(stamps, dtype=np.int64)) % modulus * unit_ns
    bad = np.flatnonzero(np.abs(step - np.diff(receive_ns)) > NS)
    if bad.size:
        i = int(bad[0]) + 1
        raise RecordingError(f"{what}: the hardware time stamp jumps by {step[i - 1] / NS:.3f} s at reading {i} "
                             f"while {(receive_ns[i] - receive_ns[i - 1]) / NS:.3f} s passed (it went backwards, or "
                             "readings were lost for longer than its wrap)")
    hardware = np.concatenate([[0], np.cumsum(step)])
    return hardware + np.min(receive_ns - hardware)


def _unwrap(raw: np.ndarray, time_ns: np.ndarray, modulus: int | None, kinematics: Kinematics,
            what: str) -> np.ndarray:
    """Counter values with the wraps undone; a step larger than the wheel can turn, or a gap long enough for
    more than half a wrap to pass unseen, raises."""
    raw = np.asarray(raw, dtype=np.int64)
    step = np.diff(raw)
    limit = kinematics.max_step(np.diff(time_ns))
    if modulus:
        step = (step + modulus // 2) % modulus - modulus // 2
        blind = np.flatnonzero(limit >= modulus // 2)
        if blind.size:
            i = int(blind[0])
            raise RecordingError(f"{what}: no reading for {(time_ns[i + 1] - time_ns[i]) / NS:.2f} s after reading "
                                 f"{i}, long enough for the counter to wrap unseen")
    bad = np.flatnonzero(np.abs(step) > limit)
    if bad.size:
        i = int(bad[0])
        raise RecordingError(f"{what}: the counter jumps {int(step[i])} counts at reading {i + 1} "
                             f"(t = {(time_ns[i + 1] - time_ns[0]) / NS:.3f} s), more than the wheel can turn in "
                             f"{(time_ns[i + 1] - time_ns[i]) / 1e6:.1f} ms: a glitch, or a wrap lost")
    return raw[0] + np.concatenate([[0], np.cumsum(step)])


def values_at(grid: np.ndarray, time_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (n, ...) linearly interpolated at the ``grid`` times, exactly the recorded value where a grid
    time is a recorded time (times relative to the first, so nanosecond clocks keep their precision)."""
    base = time_ns[0]
    x, xp = (grid - base).astype(np.float64), (time_ns - base).astype(np.float64)
    values = np.asarray(values, dtype=np.float64)
    flat = values.reshape(len(time_ns), -1)
    out = np.stack([np.interp(x, xp, column) for column in flat.T], axis=-1)
    index = np.minimum(np.searchsorted(time_ns, grid), len(time_ns) - 1)
    hit = time_ns[index] == grid
    out[hit] = flat[index[hit]]
    return out.reshape((len(grid),) + values.shape[1:])


def held_at(messages: Messages, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sequence number and speed of the newest message arrived by each grid time (-1 and 0 before the
    first)."""
    if not len(messages.time_ns):
        return np.full(len(grid), -1.0), np.zeros(len(grid))
    index = np.searchsorted(messages.time_ns, grid, side="right") - 1
    valid, safe = index >= 0, np.maximum(index, 0)
    seq = np.where(valid, np.asarray(messages.seq, dtype=np.int64)[safe], -1)
    speed = np.where(valid, np.asarray(messages.speed)[safe], 0.0)
    return seq.astype(np.float64), speed.astype(np.float64)


def _dead_reckoning(v: np.ndarray, yaw_rate: np.ndarray, dt: float, spacing: float) -> np.ndarray:
    """Poses (robots, N, 3) integrated from the measured speeds, robot i starting ``i * spacing`` m behind the
    leader: odometry, for replay (no recording of a true pose)."""
    heading = np.concatenate([np.zeros((v.shape[0], 1)), np.cumsum(yaw_rate[:, 1:] * dt, axis=1)], axis=1)
    x = np.concatenate([np.zeros((v.shape[0], 1)), np.cumsum(v[:, 1:] * np.cos(heading[:, :-1]) * dt, axis=1)], 1)
    y = np.concatenate([np.zeros((v.shape[0], 1)), np.cumsum(v[:, 1:] * np.sin(heading[:, :-1]) * dt, axis=1)], 1)
    x -= spacing * np.arange(v.shape[0])[:, None]
    return np.stack([x, y, np.arctan2(np.sin(heading), np.cos(heading))], axis=-1)


def to_run(recording: Recording, kinematics: Kinematics, sample_time: float, spacing: float = 3.0,
           what: str = "recording") -> Run:
    """The run the recording shows, sampled every ``sample_time`` s from the first instant every robot's
    encoders have a reading one sample earlier, to the last instant all have one; ``what`` names it in errors."""
    period = int(round(sample_time * NS))
    robots = recording.robots
    if len(robots) < 2:
        raise RecordingError(f"{what}: a platoon needs at least 2 robots, the recording has {len(robots)}")
    for robot in robots:
        enc = robot.encoders
        label = f"{what}, {robot.name}'s encoders"
        if len(enc.time_ns) < 2:
            raise RecordingError(f"{label}: fewer than 2 readings")
        check_increasing(enc.time_ns, label)
        interval = float(np.median(np.diff(enc.time_ns)))
        if interval > period * 1.01:
            raise RecordingError(f"{label}: recorded at {NS / interval:.1f} Hz, below the {NS / period:.0f} Hz the "
                                 f"model's {sample_time:g}-s samples need")
        for name, stream in (("gyro", robot.gyro), ("V2V messages", robot.held), ("odometry", robot.pose)):
            if stream is not None and len(stream.time_ns):
                check_increasing(stream.time_ns, f"{what}, {robot.name}'s {name}")
    start = max(int(r.encoders.time_ns[0]) for r in robots) + period
    end = min(int(r.encoders.time_ns[-1]) for r in robots)
    samples = (end - start) // period + 1 if end >= start else 0
    if samples < 2:
        raise RecordingError(f"{what}: the robots' recordings overlap for less than two samples of {sample_time:g} s")
    grid = start + period * np.arange(-1, samples, dtype=np.int64)  # one sample before the first, for the speed
    to_rad, half_radius, radius = kinematics.rad_per_count, 0.5 * kinematics.wheel_radius, kinematics.wheel_radius
    v, yaw_rate = np.empty((len(robots), samples)), np.empty((len(robots), samples))
    for i, robot in enumerate(robots):
        enc = robot.encoders
        label = f"{what}, {robot.name}'s encoders"
        counts = np.stack([_unwrap(enc.left, enc.time_ns, enc.modulus, kinematics, f"{label} (left)"),
                           _unwrap(enc.right, enc.time_ns, enc.modulus, kinematics, f"{label} (right)")], axis=1)
        at = values_at(grid, enc.time_ns, counts)
        # the testbed's measurement (qbot_lab.sim.kernels.sample_measurement), operation for operation
        left = ((at[1:, 0] - at[:-1, 0]) * to_rad) / sample_time
        right = ((at[1:, 1] - at[:-1, 1]) * to_rad) / sample_time
        v[i] = half_radius * (right + left)
        yaw_rate[i] = (radius * (right - left)) / kinematics.track
    grid = grid[1:]
    t = np.arange(samples) * sample_time
    v_des, msg_seq = np.zeros((len(robots), samples)), np.empty((len(robots) - 1, samples))
    v2v = all(r.held is not None for r in robots[1:])
    for i, robot in enumerate(robots):
        if robot.held is not None:
            seq, v_des[i] = held_at(robot.held, grid)
            if i:
                msg_seq[i - 1] = seq
        elif i:  # no V2V log: an ideal link (each sample's message held from the next sample on)
            msg_seq[i - 1] = np.arange(samples) - 1.0
            v_des[i, 1:] = v[i - 1, :-1]
    reference = recording.reference
    v_ref = held_at(Messages(reference.time_ns, np.arange(len(reference.time_ns)), reference.values), grid)[1] \
        if reference is not None else v_des[0].copy()
    gyro = np.stack([values_at(grid, r.gyro.time_ns, r.gyro.values) for r in robots]) \
        if all(r.gyro is not None and len(r.gyro.time_ns) for r in robots) else None
    if all(r.pose is not None and len(r.pose.time_ns) for r in robots):
        pose = np.stack([values_at(grid, r.pose.time_ns, r.pose.values) for r in robots])
        odometry = "recorded"
    else:
        pose, odometry = _dead_reckoning(v, yaw_rate, sample_time, spacing), "dead reckoning from the encoders"
    fault = dict(recording.fault) or {"name": recording.label}
    member = fault_member(fault)
    if member is not None and not 1 <= member <= len(robots):
        raise RecordingError(f"{what}: its fault is at member {member}, but the platoon has {len(robots)} robots")
    meta = {
        "config": {"sim": {"sample_time": sample_time, "duration": (samples - 1) * sample_time},
                   "platoon": {"robots": len(robots), "spacing": spacing}},
        "fault": fault,
        "robots": [r.name for r in robots],
        "seed": None,
        "source": {**recording.source, "clock": {r.name: r.encoders.clock for r in robots},
                   "start_ns": int(grid[0]), "v2v": "recorded" if v2v else "not recorded: an ideal link assumed",
                   "pose": odometry, "kinematics": {"wheel_radius": kinematics.wheel_radius,
                                                    "track": kinematics.track,
                                                    "counts_per_turn": kinematics.counts_per_turn}},
    }
    return Run(t=t, v=v, yaw_rate=yaw_rate, v_ref=v_ref, v_des=v_des, pose=pose, msg_seq=msg_seq,
               label=recording.label, meta=meta, gyro=gyro)


def _sample_counts(run: Run, kinematics: Kinematics, sample_time: float) -> np.ndarray:
    """Each robot's (left, right) counter at each sample, (robots, N + 1, 2) with one sample before the first,
    recovered from the run's speeds (the testbed measures them from integer counts over each sample)."""
    to_rad, radius = kinematics.rad_per_count, kinematics.wheel_radius
    right = 0.5 * (run.v / (0.5 * radius) + run.yaw_rate * kinematics.track / radius)
    left = 0.5 * (run.v / (0.5 * radius) - run.yaw_rate * kinematics.track / radius)
    steps = np.rint(np.stack([left, right], axis=-1) * sample_time / to_rad).astype(np.int64)
    return np.concatenate([np.zeros((run.robots, 1, 2), dtype=np.int64), np.cumsum(steps, axis=1)], axis=1)


def from_run(run: Run, kinematics: Kinematics, rate: float | None = None, modulus: int | None = 65536,
             start_ns: int = 0) -> Recording:
    """The recording a platoon's robots would have made of ``run``: counters from one sample before the first
    (starting at 0 and wrapping at ``modulus``), read ``rate`` times a second (default: once a sample; between
    samples, the counts of a wheel turning steadily), the gyro, the messages each robot held (one arrival per
    change), the true poses as odometry, the reference; times from ``start_ns``."""
    sample_time = float(run.meta["config"]["sim"]["sample_time"])
    period = int(round(sample_time * NS))
    per_sample = 1 if rate is None else rate * sample_time
    if not per_sample >= 1 or abs(per_sample - round(per_sample)) > 1e-9 or period % round(per_sample):
        raise RecordingError(f"the rate must be a whole multiple of the runs' {1 / sample_time:g} Hz, got {rate!r}")
    per_sample = int(round(per_sample))
    counts = _sample_counts(run, kinematics, sample_time)
    times = start_ns + period * np.arange(-1, run.samples, dtype=np.int64)
    fine = start_ns + (period // per_sample) * np.arange(-per_sample, run.samples * per_sample - per_sample + 1)
    sample_grid = start_ns + period * np.arange(run.samples, dtype=np.int64)
    names = [str(name) for name in run.meta.get("robots", [f"qbot{j + 1}" for j in range(run.robots)])]
    robots = []
    for i in range(run.robots):
        fine_counts = np.floor(np.stack([np.interp(fine - times[0], times - times[0], counts[i, :, s])
                                         for s in range(2)], axis=1)).astype(np.int64)
        raw = fine_counts % modulus if modulus else fine_counts
        encoders = Encoders(time_ns=fine, left=raw[:, 0], right=raw[:, 1], modulus=modulus, clock="receive")
        gyro = Series(sample_grid, run.gyro[i]) if run.gyro is not None else None
        if i == 0:
            held = Messages(sample_grid, np.arange(run.samples), run.v_des[0])
        else:
            seq = run.msg_seq[i - 1].astype(np.int64)
            change = (seq >= 0) & ((seq != np.concatenate([[-2], seq[:-1]]))
                                   | (run.v_des[i] != np.concatenate([[np.nan], run.v_des[i, :-1]])))
            held = Messages(sample_grid[change], seq[change], run.v_des[i][change])
        robots.append(RobotRecording(name=names[i], encoders=encoders, gyro=gyro, held=held,
                                     pose=Series(sample_grid, run.pose[i])))
    fault = dict(run.meta.get("fault", {"name": run.label}))
    source = {"simulated": {"seed": run.meta.get("seed")}}
    return Recording(robots=tuple(robots), label=run.label, fault=fault, source=source,
                     reference=Series(sample_grid, run.v_ref))
