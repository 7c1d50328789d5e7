"""The physics and the robots' own control loops, for a batch of platoon runs stepped together.

One :class:`Testbed` holds ``runs`` copies of the composed platoon in a :class:`mujoco.batch.Batch` and runs each
robot's wheel-speed loop, vectorised over runs, robots and wheels, at the controller rate. It knows nothing of
references, messages or faults: it takes desired (v, omega) per robot and returns encoder measurements, one
logging sample at a time. The platoon logic lives in :mod:`qbot_lab.sim.experiment`. The wheel loop runs
compiled inside MuJoCo's step, a whole sample per call (:mod:`qbot_lab.sim.kernels`); its numpy version, which
gives the same bits, stays as the reference (``compiled=False``).

In the lab tier (:mod:`qbot_lab.sim.lab`) the same loop runs through a :class:`~qbot_lab.sim.drivetrain.DriveTrain`
(drive-train friction, backlash, loop jitter, battery supply, driver dead band), reads its encoders at the
base's sensor rate, and the floor and casters take per-run friction.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np

from qbot_lab.errors import ConfigError, SimulationError
from qbot_lab.sim.config import ExperimentConfig
from qbot_lab.sim.control import WheelSpeedPI, counts_to_speed, encoder_counts, encoder_reading, wheel_setpoints
from qbot_lab.sim.drivetrain import DriveTrain
from qbot_lab.sim.kernels import WheelKernel, planar_poses, sample_measurement, userdata_size
from qbot_lab.sim.lab import LabConfig, LabState
from qbot_lab.sim.rangefinder import RAYS, add_rangefinders
from qbot_lab.sim.scene import compose_platoon, robot_geometry, robot_prefix

__all__ = ["Measurement", "Testbed"]

WHEELS = ("left_wheel", "right_wheel")
CASTERS = ("front_caster", "back_caster")
#: Model fields that manufacturing tolerances change, per run.
_TOLERANCED = ("body_mass", "body_inertia", "geom_size", "geom_rbound", "geom_aabb", "actuator_gainprm")


@dataclass(frozen=True, slots=True)
class Measurement:
    """What the robots measure at one logging sample, plus the true pose for the record.

    Attributes
    ----------
    time : float
        Simulation time in s.
    v : ndarray, shape (runs, robots)
        Forward speed from encoder-count differences over the last sample period, in m/s.
    yaw_rate : ndarray, shape (runs, robots)
        Turn rate from the same counts, in rad/s.
    pose : ndarray, shape (runs, robots, 3)
        True x (m), y (m) and heading (rad) of each robot.
    true_yaw_rate : ndarray, shape (runs, robots)
        True turn rate of each robot's base in rad/s (what a gyro senses).
    """

    time: float
    v: np.ndarray
    yaw_rate: np.ndarray
    pose: np.ndarray
    true_yaw_rate: np.ndarray


def _robot_edit(lab: LabConfig | None, frame_rate: float | None):
    """The compile-time changes to one robot's spec, or None: the lab's casters that drag on the floor and tyres
    whose own friction (set per run) decides their contacts (MuJoCo otherwise takes the larger of tyre's and
    floor's); the depth sensor's rays, cast ``frame_rate`` times a s (None: no rays)."""
    if lab is None and frame_rate is None:
        return None

    def edit(spec, index: int) -> None:  # every robot alike
        if lab is not None and lab.caster_friction:
            for name in CASTERS:
                spec.geom(name).condim = 3
        if lab is not None and lab.wheel_friction:
            for name in WHEELS:
                spec.geom(name.replace("wheel", "tyre")).priority = 2
        if frame_rate is not None:
            add_rangefinders(spec, frame_rate)
    return edit


class Testbed:
    """``runs`` platoons stepped together in C, with the robots' PI wheel loops vectorised in numpy.

    Parameters
    ----------
    config : ExperimentConfig
        Time grid, controller gains and platoon layout.
    runs : int
        Number of independent runs stepped together.
    threads : int
        MuJoCo batch threads (results are bit-identical for any count).
    robot_xml : Path, optional
        Robot MJCF to use instead of the packaged QBot 2e.
    compiled : bool
        Run the wheel loop inside MuJoCo's step (:mod:`qbot_lab.sim.kernels`) rather than in numpy between
        steps; the bits are the same.
    """

    def __init__(self, config: ExperimentConfig, runs: int = 1, threads: int = 1, robot_xml: Path | None = None,
                 compiled: bool = True):
        if runs < 1:
            raise ValueError(f"runs must be at least 1, got {runs}")
        self.config = config
        self.runs = runs
        self.robots = config.platoon.robots
        self.lab = config.lab if config.lab.enabled else None
        frame_rate = config.range.frame_rate if config.range.enabled else None
        userdata = userdata_size(2 * self.robots, config.ticks_per_sample) if compiled else 0
        self.model = compose_platoon(self.robots, config.platoon.spacing, config.sim.timestep, robot_xml,
                                     edit=_robot_edit(self.lab, frame_rate), userdata=userdata)
        # The controller's kinematic constants are the nominal robot's, as in the robot's own software.
        self.geometry = robot_geometry(self.model, robot_prefix(0))
        names = [[f"{robot_prefix(i)}{wheel}" for wheel in WHEELS] for i in range(self.robots)]
        self._wheel_qpos = np.array([[self.model.joint(n).qposadr[0] for n in row] for row in names])
        self._actuators = np.array([[self.model.actuator(n).id for n in row] for row in names])
        self._wheel_dof = np.array([[self.model.joint(n).dofadr[0] for n in row] for row in names])
        self._root_qpos = np.array([self.model.joint(f"{robot_prefix(i)}root").qposadr[0] for i in range(self.robots)])
        self._yaw_dof = np.array([self.model.joint(f"{robot_prefix(i)}root").dofadr[0] + 5 for i in range(self.robots)])
        voltage_limit = self.model.actuator_ctrlrange[self._actuators, 1]
        self.batch = mujoco.batch.Batch(self.model, nsim=runs, nthread=threads)
        self._warnings = self.batch.warning[..., 1]  # (runs, mjNWARNING) counts, live
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        # the wheels' controls as one slice where the actuators come in robot order (the composed platoon's)
        self._wheel_ctrl, self._wheel_actuators = self._ctrl, self._actuators.ravel()
        first, count = self._actuators.flat[0], self._actuators.size
        if np.array_equal(self._actuators.ravel(), np.arange(first, first + count)):
            self._wheel_ctrl, self._wheel_actuators = self._ctrl[:, first : first + count], slice(None)
        self._drive: DriveTrain | None = None
        if config.range.enabled:
            self._sensordata = self.batch.bind("sensordata")
            self._rays = np.array([[self.model.sensor(f"{robot_prefix(i)}range{j}").adr[0] for j in range(RAYS)]
                                   for i in range(self.robots)])
        self._sensor_ticks = max(1, int(round(self.lab.sensor_period / config.controller.period))) if self.lab else 1
        self._check_supply()
        shape = (runs, self.robots, 2)
        self.wheel_loop = WheelSpeedPI(
            config.controller.kp, config.controller.ki, config.controller.period, voltage_limit, shape
        )
        self._kernel = None
        if compiled:
            self._kernel = WheelKernel(self.batch, self._wheel_qpos, self._wheel_dof, self._actuators, voltage_limit,
                                       config.controller.kp, config.controller.ki, config.controller.period,
                                       config.substeps, config.ticks_per_sample)
        # a sample's wheel set-points, per tick (with the compiled loop, where it reads them)
        self._setpoint = np.zeros((config.ticks_per_sample,) + shape) if self._kernel is None else \
            self._kernel.setpoints(self.robots)
        self._tick_counts = np.zeros(shape)
        self._counts_buffer, self._measured_buffer = np.zeros(shape), np.zeros(shape)
        self._angles = np.zeros(shape)
        self._sample_counts = np.zeros(shape)
        self._encoder: tuple[np.ndarray, np.ndarray] | None = None  # faulty encoders' (gain, shift), scale_encoders
        self._ticks = 0
        self._period, self._ticks_per_sample = config.controller.period, config.ticks_per_sample  # (read per sample)
        self._nominal = {name: getattr(self.model, name).copy() for name in _TOLERANCED}
        prefixes = [robot_prefix(i) for i in range(self.robots)]
        self._robot_bodies = [[b for b in range(self.model.nbody) if self.model.body(b).name.startswith(p)]
                              for p in prefixes]
        self._side_geoms = [[[self.model.geom(f"{p}{side}_{part}").id for part in ("wheel", "tyre")]
                             for side in ("left", "right")] for p in prefixes]
        self._tyres = np.array([[self.model.geom(f"{p}{side}_tyre").id for side in ("left", "right")]
                                for p in prefixes])
        self._casters = np.array([[self.model.geom(f"{p}{name}").id for name in CASTERS] for p in prefixes])

    @property
    def time(self) -> float:
        """Simulation time in s."""
        return self._ticks * self._period

    def set_tolerances(self, mass: np.ndarray, wheel_radius: np.ndarray, motor_constant: np.ndarray) -> None:
        """Give every run its own robots: relative scales of masses and inertias (runs, robots), wheel radii
        (runs, robots, 2: left, right) and motor constants (runs, robots, 2). Ones restore the nominal robot. Call
        before :meth:`reset`. The controllers keep the nominal constants, as real robots' software does."""
        fields = {name: self.batch.expand(name) for name in _TOLERANCED}
        for name, values in fields.items():
            values[...] = self._nominal[name]
        for i in range(self.robots):
            bodies = self._robot_bodies[i]
            fields["body_mass"][:, bodies] *= mass[:, i, None]
            fields["body_inertia"][:, bodies] *= mass[:, i, None, None]
            for side, geoms in enumerate(self._side_geoms[i]):
                fields["geom_size"][:, geoms, 0] *= wheel_radius[:, i, side, None]
                fields["geom_rbound"][:, geoms] *= wheel_radius[:, i, side, None]
                fields["geom_aabb"][:, geoms, 3:] *= wheel_radius[:, i, side, None, None]
            fields["actuator_gainprm"][:, self._actuators[i], 1] *= motor_constant[:, i]
        self.batch.set_const()
        self._gainprm = fields["actuator_gainprm"]
        self._motor_constants = self._gainprm[:, self._actuators, 1].copy()  # (runs, robots, 2)

    def scale_motors(self, gain: np.ndarray) -> None:
        """From now on, each wheel's motor constant is its toleranced value times ``gain`` (runs, robots, 2): a
        weakened motor (a torque loss) has less torque per ampere and less back-EMF. Call after
        :meth:`set_tolerances`, which restores the gains of 1."""
        self._gainprm[:, self._actuators, 1] = self._motor_constants * gain

    def scale_encoders(self, gain: np.ndarray) -> None:
        """From now on, each wheel's encoder counts ``gain`` (runs, robots, 2) times its wheel's turn (below 1: it
        loses counts). Its count stays continuous: the shift of :func:`~qbot_lab.sim.control.encoder_reading`
        takes up the change at the wheels' present angles. :meth:`reset` restores exact encoders."""
        angle = self._qpos[:, self._wheel_qpos]
        gain = np.array(gain, dtype=float)
        old_gain, old_shift = self._encoder if self._encoder is not None else (np.ones_like(gain), np.zeros_like(gain))
        self._encoder = gain, old_shift + (old_gain - gain) * angle
        if self._kernel is not None:
            self._kernel.set_encoders(*self._encoder)

    def _check_supply(self) -> None:
        """Refuse a lab dead band at or above the lowest supply a run can have (the battery's low end, or the
        actuators' control range without one): no command could ever move a wheel."""
        if self.lab is None:
            return
        supply = self.lab.battery[0] if self.lab.battery else float(self.model.actuator_ctrlrange[self._actuators,
                                                                                                  1].min())
        if self.lab.dead_zone >= supply:
            raise ConfigError(f"lab.dead_zone ({self.lab.dead_zone} V) must lie below the supply ({supply:.2f} V)")

    def set_lab(self, states: list[LabState]) -> None:
        """Give every run its lab state (one per run): floor and caster friction, battery, loop jitter. Call
        after :meth:`set_tolerances` and before :meth:`reset`; only for a configuration with the lab on."""
        if self.lab is None:
            raise ValueError("set_lab needs a configuration with a [lab] departure on")
        friction = self.batch.expand("geom_friction")
        for key, geoms in (("wheel_friction", self._tyres), ("caster_friction", self._casters)):
            values = np.stack([getattr(s, key) for s in states])  # (runs, robots, 2)
            if not np.isnan(values).all():
                friction[:, geoms, 0] = values
        supply = np.broadcast_to(self.model.actuator_ctrlrange[self._actuators, 1], (self.runs, self.robots, 2))
        battery = np.array([s.battery for s in states])
        if not np.isnan(battery).all():
            supply = np.broadcast_to(battery[:, None, None], supply.shape)
            ctrlrange = self.batch.expand("actuator_ctrlrange")
            ctrlrange[:, self._actuators.ravel()] = battery[:, None, None] * np.array([-1.0, 1.0])
        jitter = np.stack([s.jitter for s in states], axis=1)  # (ticks, runs, robots)
        first = self._actuators[0, 0]  # the dcmotor's gainprm holds (resistance in ohm, motor constant K)
        resistance, constant = self.model.actuator_gainprm[first, :2]
        motor = (float(constant), float(self.model.actuator_gear[first, 0]), float(resistance))
        self._drive = DriveTrain(self.lab, (self.runs, self.robots, 2), np.array(supply), jitter, motor)
        if self._kernel is not None:
            self._kernel.set_drive(self._drive, self._sensor_ticks)

    def reset(self) -> Measurement:
        """Put every run back at the start (robots at rest in a line) and return the first sample."""
        if self.lab is not None and self._drive is None:
            raise ValueError("a lab-tier testbed needs set_lab() before reset()")
        self.batch.reset()
        self.wheel_loop.reset()
        self._ticks = 0
        self._encoder = None
        if self._drive is not None:
            self._drive.reset()
            self._measured = np.zeros_like(self._tick_counts)
        self._tick_counts[...] = self._sample_counts[...] = self._counts()
        if self._kernel is not None:
            self._kernel.reset(self._tick_counts)
        if self.config.range.enabled:
            self.batch.forward()  # the sensors of the starting state
        return self._measure()[0]

    def advance(self, v_des: np.ndarray, omega_des: np.ndarray, wheel_offset: np.ndarray | None = None) -> Measurement:
        """Run one logging sample period and return the measurement at its end.

        Parameters
        ----------
        v_des, omega_des : ndarray, shape (runs, robots) or (ticks, runs, robots)
            Desired forward speed (m/s) and turn rate (rad/s): held over the sample period, or one row per
            controller tick (``ticks = config.ticks_per_sample``).
        wheel_offset : ndarray, shape (runs, robots, 2) or (ticks, runs, robots, 2), optional
            Added to the wheel-speed commands (left, right) in m/s; motor faults use the right wheel.
        """
        ticks, period = self._ticks_per_sample, self._period
        setpoint = wheel_setpoints(self.geometry, v_des, omega_des, out=self._setpoint)
        if wheel_offset is not None:
            np.add(setpoint, np.divide(wheel_offset, self.geometry.wheel_radius), out=setpoint)
        if self._kernel is not None:
            self._advance_compiled(ticks)
        elif self._drive is not None:
            self._advance_lab(setpoint, period)
        else:
            self._advance_design(setpoint, period)
        measurement, finite = self._measure()
        self._check(finite)
        return measurement

    def _advance_compiled(self, ticks: int) -> None:
        """A sample's ticks in one MuJoCo call, the wheel loop in its control callback (the lab's battery, as
        :meth:`_advance_lab` takes it, once a sample)."""
        drive = self._drive
        if drive is None:
            self._kernel.step()
        else:
            supply = drive.supply(self.time, self._kernel.measured())
            self._kernel.step(self._ticks, drive.jitter[self._ticks : self._ticks + ticks, ..., 0], supply)
            # the last voltages, which decide the gear gap's side at the sample's encoder read
            drive.voltage = self._wheel_ctrl[:, self._wheel_actuators].reshape(self.runs, self.robots, 2).copy()
        self._ticks += ticks

    def _advance_design(self, setpoint: np.ndarray, period: float) -> None:
        """The design tier's wheel loop in numpy: exact encoder counts at every tick, a fixed supply, written into
        preallocated arrays (the reference of :class:`~qbot_lab.sim.kernels.WheelKernel`, ``compiled=False``)."""
        counts, measured, angles = self._counts_buffer, self._measured_buffer, self._angles
        substeps, step = self.config.substeps, self.batch.step
        for row in setpoint:
            np.take(self._qpos, self._wheel_qpos, axis=1, out=angles)
            encoder_counts(self._encoder_angles(angles), out=counts)
            counts_to_speed(np.subtract(counts, self._tick_counts, out=measured), period, out=measured)
            counts, self._tick_counts = self._tick_counts, counts  # the new counts are the next tick's old ones
            self._drive_wheels(self.wheel_loop(row, measured))
            step(nstep=substeps)
            self._ticks += 1
        self._counts_buffer = counts

    def _drive_wheels(self, voltage: np.ndarray) -> None:
        """Write the wheels' motor voltages (runs, robots, 2) into the controls."""
        self._wheel_ctrl[:, self._wheel_actuators] = voltage.reshape(self.runs, -1)

    def _advance_lab(self, setpoint: np.ndarray, period: float) -> None:
        """The lab's wheel loop in numpy: encoders at the sensor rate, read late; battery supply; dead band (the
        reference of the compiled loop's lab tier, ``compiled=False``)."""
        drive, hold = self._drive, self._sensor_ticks
        # the battery under the motors' current, once a sample (it changes at the platoon's pace)
        self.wheel_loop.voltage_limit = drive.supply(self.time, self._measured)
        for row in setpoint:
            if self._ticks % hold == 0:  # a sensor packet from the base: its encoders
                counts = self._counts()
                self._measured = counts_to_speed(counts - self._tick_counts, hold * period)
                self._tick_counts = counts
                drive.sense(self._measured)
            self._drive_wheels(drive.drive(self.wheel_loop(row, self._measured)))
            self.batch.step(nstep=self.config.substeps)
            self._ticks += 1

    def _counts(self) -> np.ndarray:
        if self._drive is not None:
            return self._drive.counts(self._ticks, self._qpos[:, self._wheel_qpos], self._qvel[:, self._wheel_dof],
                                      self._encoder)
        return encoder_counts(self._encoder_angles(self._qpos[:, self._wheel_qpos]))

    def _encoder_angles(self, angles: np.ndarray) -> np.ndarray:
        """The wheel ``angles`` (rad) as the encoders count them: through :meth:`scale_encoders`' gains, if set."""
        return angles if self._encoder is None else encoder_reading(angles, *self._encoder)

    def _measure(self) -> tuple[Measurement, bool]:
        """The sample's measurement, and whether the state is finite."""
        counts = None if self._drive is None else self._counts()  # None: the exact counts, taken in the kernel
        self._sample_counts, v, yaw_rate, pose, true_yaw_rate, finite = sample_measurement(
            self._qpos, self._qvel, counts, self._sample_counts, self._wheel_qpos, self._root_qpos, self._yaw_dof,
            self.config.sim.sample_time, self.geometry, self._encoder)
        return Measurement(time=self.time, v=v, yaw_rate=yaw_rate, pose=pose, true_yaw_rate=true_yaw_rate), finite

    def ray_distances(self) -> np.ndarray:
        """Each robot's depth rays: distance in m to the nearest surface along each ray (-1: nothing), shape
        (runs, robots, RAYS). Only with ``range.enabled``."""
        return self._sensordata[:, self._rays]

    def poses(self) -> np.ndarray:
        """True planar poses (x, y, heading), shape (runs, robots, 3)."""
        return planar_poses(self._qpos, self._root_qpos)

    def _check(self, finite: bool) -> None:
        """Raise if MuJoCo warned or the state went non-finite (``finite`` False) in any run: a bad run is never
        logged."""
        if finite and not np.count_nonzero(self._warnings):  # (a failed MuJoCo call has raised already)
            return
        warned = np.flatnonzero(self._warnings.sum(axis=1))
        bad = np.flatnonzero(~np.isfinite(self._qpos).all(axis=1))
        if warned.size or bad.size or np.any(self.batch.status):
            names = [mujoco.mjtWarning(k).name for k in range(mujoco.mjtWarning.mjNWARNING)
                     if self._warnings[:, k].any()]
            runs = sorted(set(warned.tolist()) | set(bad.tolist()))
            raise SimulationError(
                f"physics failed at t = {self.time:.2f} s in run(s) {runs}: "
                f"warnings {names or 'none'}, non-finite state in {bad.tolist() or 'none'}"
            )
