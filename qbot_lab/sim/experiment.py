"""The platoon experiment of paper Section 8: reference to qbot1, each follower tracks the speed it receives.

:class:`Experiment` runs a batch of runs sample by sample (reset / step, the loop a Gymnasium environment or a
user's own controller drives); :func:`simulate` runs it to the end and returns :class:`~qbot_lab.runs.Run`
records.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qbot_lab import __version__
from qbot_lab.config import to_mapping
from qbot_lab.paths import ROBOT_XML, asset_path
from qbot_lab.runs import Run
from qbot_lab.seeding import check_seed, streams
from qbot_lab.signals import band_limited_noise
from qbot_lab.sim.channel import Channel
from qbot_lab.sim.config import ExperimentConfig
from qbot_lab.sim.faults import TimeGrid, get_fault
from qbot_lab.sim.faults.base import draw_onset, from_onset
from qbot_lab.sim.lab import draw_lab, gyro_reading
from qbot_lab.sim.mitigation import Mitigation
from qbot_lab.sim.rangefinder import RangeFollower, depth_reading
from qbot_lab.sim.scene import file_digest
from qbot_lab.sim.testbed import Measurement, Testbed

__all__ = ["Observation", "Experiment", "simulate"]


@dataclass(frozen=True, slots=True)
class Observation:
    """What the platoon shows at one sample, for ``runs`` runs.

    Attributes
    ----------
    time : float
        Simulation time in s.
    v, yaw_rate : ndarray, shape (runs, robots)
        Measured forward speeds (m/s) and turn rates (rad/s), from the wheel encoders.
    v_ref : ndarray, shape (runs,)
        qbot1's desired speed at this sample in m/s.
    received : ndarray, shape (runs, robots)
        The desired speed each robot holds from now to the next sample: the reference for qbot1, the last
        message from its predecessor for the others (m/s).
    pose : ndarray, shape (runs, robots, 3)
        True x, y (m) and heading (rad).
    msg_seq : ndarray, shape (runs, robots - 1)
        Sequence number of the V2V message each follower holds (as :attr:`qbot_lab.runs.Run.msg_seq`).
    depth : ndarray, shape (runs, robots), optional
        Each robot's forward depth reading in m (NaN: nothing in range), with ``range.enabled``.
    gyro : ndarray, shape (runs, robots), optional
        Each robot's gyro yaw rate in rad/s, as the run records it (ideal in the design tier).
    """

    time: float
    v: np.ndarray
    yaw_rate: np.ndarray
    v_ref: np.ndarray
    received: np.ndarray
    pose: np.ndarray
    msg_seq: np.ndarray | None = None
    depth: np.ndarray | None = None
    gyro: np.ndarray | None = None


class Experiment:
    """Runs of the velocity-following platoon, stepped together one 0.1 s sample at a time.

    Parameters
    ----------
    config : ExperimentConfig
        The experiment's configuration (its ``fault.name`` is the fault class of every run).
    runs : int
        How many runs to step together (one per seed given to :meth:`reset`).
    threads : int
        MuJoCo batch threads; any count gives the same bits.
    robot_xml : Path, optional
        A robot MJCF to use instead of the packaged QBot 2e.
    compiled : bool
        Run the wheel loop compiled inside MuJoCo's step (the default) or in numpy; the same bits.
    """

    def __init__(self, config: ExperimentConfig, runs: int = 1, threads: int = 1, robot_xml: Path | None = None,
                 compiled: bool = True):
        self.config = config
        self.robot_xml = Path(robot_xml) if robot_xml is not None else asset_path(ROBOT_XML)
        self.testbed = Testbed(config, runs=runs, threads=threads, robot_xml=self.robot_xml, compiled=compiled)
        self.fault = get_fault(config.fault.name)
        self.grid = TimeGrid.of(config)
        self.samples = config.sim.samples
        self.times = self.grid.samples
        self._k = -1

    @property
    def runs(self) -> int:
        """Number of runs stepped together."""
        return self.testbed.runs

    @property
    def done(self) -> bool:
        """True once the last sample of the run has been observed."""
        return self._k >= self.samples - 1

    def reset(self, seeds: Sequence[int]) -> Observation:
        """Start one run per seed; returns the observation at t = 0."""
        seeds = [check_seed(s) for s in seeds]
        if len(seeds) != self.runs:
            raise ValueError(f"need {self.runs} seeds, got {len(seeds)}")
        self.seeds = seeds
        rngs = [streams(seed) for seed in seeds]
        cfg, ref = self.config, self.config.reference
        self.v_ref = np.stack([
            band_limited_noise(r["reference"], duration=cfg.sim.duration, amplitude=ref.amplitude,
                               period=ref.period)(self.times)
            for r in rngs
        ])
        self.tolerances = [_draw_tolerances(r["robot"], cfg) for r in rngs]
        mass, radius, motor = (np.stack([t[name] for t in self.tolerances]) for name in _TOLERANCES)
        self.testbed.set_tolerances(mass, _wheel_radii(radius, np.stack([t.get("wheel_mismatch", np.zeros(
            cfg.platoon.robots)) for t in self.tolerances])), motor)
        self.lab = None
        if cfg.lab.enabled:
            sensor_rate = 1.0 / (cfg.lab.sensor_period or cfg.controller.period)
            self.lab = [draw_lab(r["lab"], cfg.lab, cfg.platoon.robots, len(self.grid.ticks), self.samples,
                                 sensor_rate) for r in rngs]
            self.testbed.set_lab(self.lab)
            self._gyro = {name: np.stack([getattr(s, name) for s in self.lab])
                          for name in ("gyro_bias", "gyro_scale", "gyro_noise")}
        realizations = [self.fault.realize(r["fault"], cfg, self.grid) for r in rngs]
        if cfg.fault.onset != (0.0, 0.0) and self.fault.name != "none":  # drawn after the class's own draws
            for r, realization in zip(rngs, realizations):
                onset = draw_onset(r["fault"], cfg)
                from_onset(realization.effects, self.grid, onset)
                # a zoo attack that begins later than the onset records its own start
                realization.params["onset"] = max(onset, realization.params.get("onset", 0.0))
        self.fault_params = [f.params for f in realizations]
        effects = [f.effects for f in realizations]
        ticks = cfg.ticks_per_sample
        wheel = np.stack([e.wheel_offset for e in effects], axis=1)  # (T, runs, robots, 2)
        # the motor faults' wheel commands (None when no run of the batch has any)
        self._wheel_offset = wheel.reshape((self.samples - 1, ticks) + wheel.shape[1:]) if wheel.any() else None
        self._payload_offset = np.stack([e.payload_offset for e in effects])
        self._payload_gain, self._payload_source, motor, encoder = _departures(effects, self.samples)
        # the wheels' gains (runs, robots, 2, K) and the testbed's call that applies them, for the faults that have any
        self._wheel_gains = [(apply, gains) for apply, gains in ((self.testbed.scale_motors, motor),
                                                                 (self.testbed.scale_encoders, encoder))
                             if gains is not None]
        self._wheel_gains_applied: list[np.ndarray | None] = [None] * len(self._wheel_gains)
        wifi = [r["wifi"] for r in rngs]
        self.channel = Channel(cfg.channel, [r["channel"] for r in rngs], self.times,
                               np.stack([e.link_delay for e in effects]), np.stack([e.link_drop for e in effects]),
                               wifi_rngs=wifi)
        # With a reference link, the channel's first link is the computer's to qbot1, then the V2V links.
        self._reference_link = cfg.channel.reference_link
        if self._reference_link:
            shape = (self.runs, 1, self.samples)
            reference = Channel(cfg.channel, wifi, self.times, np.zeros(shape), np.zeros(shape, dtype=bool),
                                wifi_rngs=wifi)
            self.channel = Channel.joined([reference, self.channel])
        self._tick_times = self.grid.ticks.reshape(self.samples - 1, ticks)
        # the receivers look at every controller tick, then once more at each sample (the observation's)
        self.channel.listen(np.concatenate([self.grid.ticks, self.times]))
        self._ticks_per_sample = ticks
        self._commands = np.zeros((ticks, self.runs, self.testbed.robots))  # the platoon law's, per tick
        shape = (self.runs, self.testbed.robots, self.samples)
        links = (self.runs, self.testbed.robots - 1, self.samples)
        self._log = {"v": np.zeros(shape), "yaw_rate": np.zeros(shape), "gyro": np.zeros(shape),
                     "v_des": np.zeros(shape), "pose": np.zeros(shape + (3,)), "msg_seq": np.zeros(links),
                     "depth": np.zeros(shape)}
        self._follower = None
        if cfg.range.enabled:
            self._depth_noise = np.stack([r["range"].standard_normal(shape[1:]) for r in rngs])  # (runs, R, K)
        self._k = 0
        return self._observe(self.testbed.reset())

    def step(self, v_des: np.ndarray | None = None, omega_des: np.ndarray | None = None,
             mitigation: Mitigation | None = None) -> Observation:
        """Advance one sample period.

        By default qbot1 tracks the reference and each follower the speed it holds from the V2V link, checked
        at every controller tick (the platoon law); ``mitigation`` changes that law as it orders (needs
        ``range.enabled``). Pass ``v_des`` (runs, robots) in m/s and/or ``omega_des`` (runs, robots) in rad/s to
        drive the robots with a controller of your own.
        """
        if self._k < 0:
            raise RuntimeError("call reset() before step()")
        if self.done:
            raise RuntimeError(f"the run has ended at {self.config.sim.duration} s; call reset()")
        k = self._k
        if mitigation is not None and self._follower is None:
            raise ValueError("a mitigation needs range.enabled = true (the followers' range law)")
        ranged = self._range_command(mitigation)
        if v_des is None:
            ticks = self._ticks_per_sample
            held, seq = self.channel.receive(slice(k * ticks, (k + 1) * ticks))  # (ticks, runs, links)
            v = self._commands
            if self._reference_link:
                v[...] = held
            else:
                v[:, :, 0], v[:, :, 1:] = self.v_ref[:, k], held
            if mitigation is not None:
                v = self._mitigate(v, seq[..., -(self.testbed.robots - 1):], ranged, mitigation, k)
        else:
            v = np.broadcast_to(np.asarray(v_des, dtype=float), self._received.shape)
        omega = 0.0 if omega_des is None else np.broadcast_to(np.asarray(omega_des, dtype=float), self._received.shape)
        self._log["v_des"][:, :, k] = v[0] if v.ndim == 3 else v
        offset = None if self._wheel_offset is None else self._wheel_offset[k]
        for i, (apply, gains) in enumerate(self._wheel_gains):  # applied where they change (an onset)
            if not np.array_equal(gains[..., k], self._wheel_gains_applied[i]):
                self._wheel_gains_applied[i] = gains[..., k]
                apply(gains[..., k])
        measurement = self.testbed.advance(v, omega, offset)
        self._k += 1
        return self._observe(measurement)

    def _range_command(self, mitigation: Mitigation | None) -> np.ndarray | None:
        """The range law's desired speeds (runs, robots; NaN without a reading), updated every sample so that its
        rate filter is warm when a mitigation switches it in."""
        if self._follower is None:
            return None
        gap = np.ones(self.runs) if mitigation is None else mitigation.gap_scale
        return self._follower.command(self._depth, self._v, gap)

    def _mitigate(self, v: np.ndarray, seq: np.ndarray, ranged: np.ndarray, mitigation: Mitigation,
                  k: int) -> np.ndarray:
        """The platoon law under ``mitigation``: v (ticks, runs, robots) as the links deliver it, seq (ticks,
        runs, robots - 1) the held messages' sequence numbers."""
        v = np.array(v)
        v[:, :, 0] *= mitigation.speed_scale
        age = self._tick_times[k][:, None, None] - self.config.sim.sample_time * seq
        max_age = mitigation.max_age[None, :, 1:]
        stale = np.isfinite(max_age) & ((seq < 0) | (age > max_age + 1e-9))
        use_range = (mitigation.follow_range[None, :, 1:] | stale) & np.isfinite(ranged[None, :, 1:])
        v[:, :, 1:] = np.where(use_range, ranged[None, :, 1:], v[:, :, 1:])
        return v

    def _observe(self, m: Measurement) -> Observation:
        k = self._k
        self._log["gyro"][:, :, k] = m.true_yaw_rate  # the gyro's errors are added in records()
        for name in ("v", "yaw_rate", "pose"):
            self._log[name][:, :, k] = getattr(m, name)
        depth = None
        if self.config.range.enabled:
            distances = self.testbed.ray_distances()
            depth = depth_reading(distances, self._depth_noise[:, :, k], self.config.range)
            if self._follower is None:  # the gap to hold: the true depth at the start
                true = depth_reading(distances, np.zeros(depth.shape), self.config.range)
                self._follower = RangeFollower(self.config.range, self.config.sim.sample_time, true)
            self._log["depth"][:, :, k] = depth
            self._depth, self._v = depth, m.v
        # V2V: robots 1 .. R-1 send their measured speed (as a fault falsifies it) at every sample.
        sent = m.v[:, :-1]
        if self._payload_source is not None:  # a stale or replayed speed of the sender's
            sent = np.take_along_axis(self._log["v"][:, :-1], self._payload_source[:, :, k, None], axis=2)[..., 0]
        if self._payload_gain is not None:
            sent = sent * self._payload_gain[:, :, k]
        payload = sent + self._payload_offset[:, :, k]
        reference = self.v_ref[:, k, None]
        if self._reference_link:  # and the computer sends qbot1 its reference, over its own link
            payload = np.concatenate([reference, payload], axis=-1)
        self.channel.send(k, payload)
        held, seq = self.channel.receive(len(self.grid.ticks) + k)  # the sample's row, after every tick's
        received = held if self._reference_link else np.concatenate([reference, held], axis=-1)
        self._log["msg_seq"][:, :, k] = seq[:, 1:] if self._reference_link else seq  # the V2V links
        self._received = received
        if self.done:
            self._log["v_des"][:, :, k] = received
        return Observation(time=m.time, v=m.v, yaw_rate=m.yaw_rate, v_ref=self.v_ref[:, k],
                           received=received, pose=m.pose, msg_seq=self._log["msg_seq"][:, :, k], depth=depth,
                           gyro=self._gyro_reading(slice(k, k + 1))[..., 0])

    def _gyro_reading(self, samples: slice) -> np.ndarray:
        """The gyros' readings (rad/s), (runs, robots, samples), at ``samples``: the true yaw rates with the lab's
        errors (drawn per run before it starts) where it has a gyro, the true rates otherwise."""
        true_rate = self._log["gyro"][..., samples]
        if self.lab is None or not self.config.lab.gyro_enabled:
            return true_rate
        g = self._gyro
        return gyro_reading(true_rate, g["gyro_bias"][..., None], g["gyro_scale"][..., None],
                            g["gyro_noise"][..., samples], self.config.lab.gyro_resolution)

    def records(self) -> list[Run]:
        """The finished runs as :class:`Run` records (one per seed)."""
        if not self.done:
            raise RuntimeError("the runs are not finished")
        gyro = self._gyro_reading(slice(None))
        return [
            Run(t=self.times.copy(), v=self._log["v"][i], yaw_rate=self._log["yaw_rate"][i], v_ref=self.v_ref[i],
                v_des=self._log["v_des"][i], pose=self._log["pose"][i], msg_seq=self._log["msg_seq"][i],
                label=self.fault.name, meta=self._meta(i), gyro=gyro[i],
                depth=self._log["depth"][i] if self.config.range.enabled else None)
            for i in range(self.runs)
        ]

    def _meta(self, i: int) -> dict[str, Any]:
        import mujoco

        meta = {
            "seed": self.seeds[i],
            "config": to_mapping(self.config),
            "fault": {"name": self.fault.name, **self.fault_params[i]},
            "tolerances": {name: np.asarray(value).tolist() for name, value in self.tolerances[i].items()},
            "channel": self.channel.statistics(i),
            "robots": [f"qbot{j + 1}" for j in range(self.testbed.robots)],
            "model": {"robot_xml": self.robot_xml.name, "sha256": file_digest(self.robot_xml)},
            "versions": {"qbot_lab": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__},
        }
        if self.lab is not None:
            meta["lab"] = self.lab[i].params()
        if self._reference_link:
            meta["reference_channel"], *meta["channel"] = meta["channel"]
        return meta


_TOLERANCES = ("mass", "wheel_radius", "motor_constant")


def _departures(effects: list, samples: int) -> tuple[np.ndarray | None, ...]:
    """The runs' payload gains and sources (runs, links, K), motor and encoder gains (runs, robots, 2, K), each
    None where no run of the batch departs from 1 or from its own sample (so that a batch without them skips their
    work)."""
    gain = np.stack([e.payload_gain for e in effects])
    source = np.stack([e.payload_source for e in effects])
    motor = np.stack([e.motor_gain for e in effects])
    encoder = np.stack([e.encoder_gain for e in effects])
    own = np.arange(samples)
    if np.any(source > own):
        raise ValueError("a fault's message carries a speed its sender has not measured yet")
    return (gain if np.any(gain != 1.0) else None, source if np.any(source != own) else None,
            motor if np.any(motor != 1.0) else None, encoder if np.any(encoder != 1.0) else None)


def _draw_tolerances(rng: np.random.Generator, config: ExperimentConfig) -> dict[str, np.ndarray]:
    """One run's relative scales: mass and wheel radius per robot, motor constant per wheel (uniform), and
    the right-minus-left wheel radius difference per robot when ``tolerance.wheel_mismatch`` is on."""
    tol, robots = config.tolerance, config.platoon.robots
    drawn = {
        "mass": 1.0 + tol.mass * rng.uniform(-1, 1, robots),
        "wheel_radius": 1.0 + tol.wheel_radius * rng.uniform(-1, 1, robots),
        "motor_constant": 1.0 + tol.motor_constant * rng.uniform(-1, 1, (robots, 2)),
    }
    if tol.wheel_mismatch:  # drawn last: the design tier's draws are unchanged
        drawn["wheel_mismatch"] = tol.wheel_mismatch * rng.uniform(-1, 1, robots)
    return drawn


def _wheel_radii(scale: np.ndarray, mismatch: np.ndarray) -> np.ndarray:
    """Per-wheel radius scales (runs, robots, 2: left, right) from a robot's scale and its relative mismatch."""
    if not mismatch.any():
        return np.repeat(scale[..., None], 2, axis=-1)
    return scale[..., None] * (1.0 + 0.5 * mismatch[..., None] * np.array([-1.0, 1.0]))


def simulate(
    config: ExperimentConfig,
    seeds: Sequence[int],
    *,
    threads: int = 1,
    robot_xml: Path | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[Run]:
    """Simulate one run per seed, all stepped together, and return their records.

    ``progress``, if given, is called with the number of samples advanced after each sample.
    """
    experiment = Experiment(config, runs=len(seeds), threads=threads, robot_xml=robot_xml)
    experiment.reset(seeds)
    while not experiment.done:
        experiment.step()
        if progress is not None:
            progress(1)
    return experiment.records()
