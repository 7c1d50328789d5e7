"""The testbed's innermost loops, compiled with numba: the wheel loop inside MuJoCo's step, and the measurement at
the end of each sample.

:class:`WheelKernel`: :class:`~qbot_lab.sim.testbed.Testbed` steps every run's 10 controller ticks of a sample
(two physics steps each) in one ``Batch.step`` call. At the first physics step of each tick MuJoCo calls
``mjcb_control``, here a numba ``cfunc``, which does what the testbed's numpy loops do, operation for operation
(so the bits are the same): read the wheel angles, quantise them to encoder counts, take the speed from the
difference over the tick, run the PI loop with its clamp and back-calculation, and write the motor voltages; in
the lab tier, as :class:`~qbot_lab.sim.drivetrain.DriveTrain` does, read the encoders only at the base's sensor
packets, late by the tick's jitter and across the gear gap, and drive through the friction and dead band, on
the battery's supply (computed in numpy once a sample). Its state (the integrators, the last counts and speeds,
the friction's side) and the sample's set-points and jitter live in each run's ``mjData.userdata``, which the
batch keeps with the rest of the state, so any number of threads gives the same bits. The callback is installed
only for the duration of :meth:`WheelKernel.step` and does nothing unless the userdata's flag holds its mark
(set by :meth:`WheelKernel.step`, cleared by the callback at the call's last step). ``mjData``'s layout is
MuJoCo's build's own: the offsets of its ``qpos``, ``ctrl`` and ``userdata`` pointers are found once per process
by looking for the addresses of a fresh ``MjData``'s arrays in its struct (:func:`data_offsets`; ``qvel``'s
pointer follows ``qpos``'s).

:func:`sample_measurement`: the measurement at each sample (the encoders' counts and speeds, the true poses and
turn rates) in one call instead of some twenty numpy operations, in the numpy version's order of operations.
"""

from __future__ import annotations

import ctypes
import functools
import math

import mujoco
import numpy as np

from qbot_lab.sim.control import COUNTS_PER_RAD, RAD_PER_COUNT

__all__ = ["HEADER", "WheelKernel", "data_offsets", "planar_poses", "sample_measurement", "userdata_size"]

# userdata layout (float64): the header, then blocks of one entry per wheel, then the sample's set-points
# (ticks x wheels) and, in the lab tier, each tick's loop jitter (ticks x robots)
(_FLAG, _STEP, _TICK0, _SUBSTEPS, _TICKS, _WHEELS, _KP, _KIDT, _TO_COUNTS, _TO_RAD, _NQ, _NV, _NU, _LAB, _HOLD,
 _SENSE_INTERVAL, _FRICTION_VOLTS, _DEAD_ZONE, _HALF_PLAY, _BANDED, _ENCODED) = range(21)
HEADER = 21
(_QPOS_ADR, _QVEL_ADR, _CTRL_ADR, _HIGH, _LOW, _INTEGRAL, _TICK_COUNTS, _MEASURED, _OFFSET, _BAND, _ENCODER_GAIN,
 _ENCODER_SHIFT) = range(12)
_BLOCKS = 12
_ACTIVE = 334599.0  # the flag's mark while a step runs the loop: no stray value of another model's userdata
# a sample's measurement per run and robot (sample_measurement): speed, turn rate, pose (x, y, heading), true turn
# rate, and the heading's arctan2 arguments
_V, _YAW_RATE, _POSE, _TRUE_YAW_RATE, _SIN, _COS = 0, 1, 2, 5, 6, 7
_FIELDS = 8


def userdata_size(wheels: int, ticks: int) -> int:
    """Doubles of userdata a model needs for ``wheels`` wheels and ``ticks`` controller ticks a sample."""
    return HEADER + _BLOCKS * wheels + ticks * wheels + ticks * (wheels // 2)


@functools.cache
def data_offsets() -> tuple[int, int, int]:
    """Byte offsets of the ``qpos``, ``ctrl`` and ``userdata`` pointers in this MuJoCo build's ``mjData``."""
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><size nuserdata="3"/><worldbody><body><joint name="j"/><geom size=".1"/></body></worldbody>'
        '<actuator><motor joint="j"/></actuator></mujoco>')
    data = mujoco.MjData(model)
    names = ("qpos", "qvel", "ctrl", "userdata")
    address = {name: getattr(data, name).ctypes.data for name in names}
    # A pointer's value also sits in the fields just before it that point at empty arrays (and mjData.buffer
    # holds qpos's address), so each field is the last of its candidates, qpos the one just before qvel. The
    # scan reads no further than 64 words past the first hits, well inside the struct.
    words = np.zeros(0, dtype=np.uint64)
    while words.size < 1 << 20:
        words = np.ctypeslib.as_array((ctypes.c_uint64 * (words.size + 4096)).from_address(data._address))
        hits = {name: np.flatnonzero(words == address[name]) for name in names}
        if all(h.size for h in hits.values()) and max(h[0] for h in hits.values()) + 64 < words.size:
            qpos = [int(i) for i in hits["qpos"] if i + 1 in hits["qvel"]]
            if len(qpos) == 1:
                return 8 * qpos[0], 8 * int(hits["ctrl"][-1]), 8 * int(hits["userdata"][-1])
            break
    raise RuntimeError("cannot locate mjData's qpos, ctrl and userdata pointers in this MuJoCo build")


@functools.cache
def _callback():
    """The compiled ``mjcb_control`` (numba ``cfunc``; compiled once per process)."""
    import numba
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def as_pointer(typingctx, address):
        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], cgutils.voidptr_t)
        return types.voidptr(address), codegen

    @numba.njit(inline="always")
    def _sign(x):
        """numpy's sign of a float: -1, 0 or 1 (+0 for either zero), NaN for NaN."""
        return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else (0.0 if x == 0.0 else x))

    qpos_offset, ctrl_offset, userdata_offset = data_offsets()
    words = max(qpos_offset, ctrl_offset, userdata_offset) // 8 + 1

    @numba.cfunc(types.void(types.voidptr, types.voidptr), nopython=True, error_model="numpy")
    def control(model, data):
        fields = numba.carray(data, words, np.uint64)
        address = fields[userdata_offset // 8]
        if address == 0:
            return
        u = numba.carray(as_pointer(address), HEADER, np.float64)
        if u[_FLAG] != _ACTIVE:
            return
        step, substeps, ticks, wheels = int(u[_STEP]), int(u[_SUBSTEPS]), int(u[_TICKS]), int(u[_WHEELS])
        u[_STEP] = step + 1
        if step + 1 >= ticks * substeps:  # the call's last physics step: the flag is cleared
            u[_FLAG] = 0.0
        if step % substeps != 0:  # the controller acts at a tick's first physics step only
            return
        u = numba.carray(as_pointer(address), HEADER + _BLOCKS * wheels + ticks * wheels + ticks * (wheels // 2),
                         np.float64)
        qpos = numba.carray(as_pointer(fields[qpos_offset // 8]), int(u[_NQ]), np.float64)
        qvel = numba.carray(as_pointer(fields[qpos_offset // 8 + 1]), int(u[_NV]), np.float64)
        ctrl = numba.carray(as_pointer(fields[ctrl_offset // 8]), int(u[_NU]), np.float64)
        kp, kidt, to_counts, to_rad = u[_KP], u[_KIDT], u[_TO_COUNTS], u[_TO_RAD]
        tick = step // substeps
        setpoints = HEADER + _BLOCKS * wheels + tick * wheels
        lab, encoded = u[_LAB] == 1.0, u[_ENCODED] == 1.0
        # encoders read every HOLD ticks (the design tier: every tick, exactly; the lab's base: late)
        sensed = (int(u[_TICK0]) + tick) % int(u[_HOLD]) == 0
        interval = u[_SENSE_INTERVAL]
        jitter = HEADER + _BLOCKS * wheels + ticks * wheels + tick * (wheels // 2)
        for w in range(wheels):
            measured = HEADER + _MEASURED * wheels + w
            out = int(u[HEADER + _CTRL_ADR * wheels + w])
            if sensed:
                # encoder_counts / DriveTrain.counts, counts_to_speed, DriveTrain.sense, in their operations' order
                angle = qpos[int(u[HEADER + _QPOS_ADR * wheels + w])]
                if lab:
                    angle = angle + qvel[int(u[HEADER + _QVEL_ADR * wheels + w])] * u[jitter + w // 2]
                    if u[_HALF_PLAY] != 0.0:
                        angle = angle + u[_HALF_PLAY] * _sign(ctrl[out])
                if encoded:  # encoder_reading: a faulty encoder's gain and its continuity shift
                    angle = angle * u[HEADER + _ENCODER_GAIN * wheels + w] + u[HEADER + _ENCODER_SHIFT * wheels + w]
                counts = math.floor(angle * to_counts)
                previous = HEADER + _TICK_COUNTS * wheels + w
                u[measured] = ((counts - u[previous]) * to_rad) / interval
                u[previous] = counts
                if lab and u[_FRICTION_VOLTS] != 0.0:
                    offset = u[_FRICTION_VOLTS] * _sign(u[measured])
                    u[HEADER + _OFFSET * wheels + w] = offset
                    u[HEADER + _BAND * wheels + w] = (u[_DEAD_ZONE] + u[_FRICTION_VOLTS]) - abs(offset)
            # WheelSpeedPI.__call__
            integral = HEADER + _INTEGRAL * wheels + w
            error = u[setpoints + w] - u[measured]
            u[integral] = u[integral] + kidt * error
            proportional = kp * error
            raw = proportional + u[integral]
            voltage = max(raw, u[HEADER + _LOW * wheels + w])
            voltage = min(voltage, u[HEADER + _HIGH * wheels + w])
            if voltage != raw:
                u[integral] = voltage - proportional
            if u[_BANDED] == 1.0:  # DriveTrain.drive: the dead band (and stiction), less the friction voltage
                band = u[HEADER + _BAND * wheels + w]
                voltage = (voltage - u[HEADER + _OFFSET * wheels + w]) * (1.0 if abs(voltage) >= band else 0.0)
            ctrl[out] = voltage

    return control


class WheelKernel:
    """The compiled wheel loop of a batch whose model has :func:`userdata_size` doubles of userdata.

    Parameters
    ----------
    batch : mujoco.batch.Batch
        The runs.
    qpos_adr, qvel_adr, ctrl_adr : ndarray of int, shape (robots, 2)
        Each wheel's joint angle in ``qpos``, its speed in ``qvel`` and its motor's index in ``ctrl``.
    voltage_limit : ndarray, shape (robots, 2)
        Supply voltage per wheel in V (the lab's battery replaces it every sample).
    kp, ki : float
        PI gains in V per rad/s and V per rad.
    period : float
        Controller period in s.
    substeps, ticks : int
        Physics steps per controller tick, controller ticks per :meth:`step`.
    """

    def __init__(self, batch, qpos_adr: np.ndarray, qvel_adr: np.ndarray, ctrl_adr: np.ndarray,
                 voltage_limit: np.ndarray, kp: float, ki: float, period: float, substeps: int, ticks: int):
        self.batch, self.ticks, self.substeps = batch, ticks, substeps
        self.wheels = qpos_adr.size
        self.userdata = batch.bind("userdata")
        if self.userdata.shape[1] < userdata_size(self.wheels, ticks):
            raise ValueError(f"the model has {self.userdata.shape[1]} doubles of userdata; the wheel loop needs "
                             f"{userdata_size(self.wheels, ticks)}")
        self._header = np.zeros(HEADER)
        model = batch.model
        self._header[[_SUBSTEPS, _TICKS, _WHEELS, _NQ, _NV, _NU]] = (substeps, ticks, self.wheels, model.nq,
                                                                     model.nv, model.nu)
        # the constants as the numpy loop computes them (the same doubles); the design tier reads every tick
        self._header[[_KP, _KIDT, _HOLD, _SENSE_INTERVAL]] = kp, ki * period, 1, period
        self._period = period
        self._header[[_TO_COUNTS, _TO_RAD]] = COUNTS_PER_RAD, RAD_PER_COUNT
        self._addresses = [qpos_adr.ravel(), qvel_adr.ravel(), ctrl_adr.ravel()]
        self._limit = np.asarray(voltage_limit, dtype=float).ravel()
        self._band = 0.0  # the lab's dead band (and stiction) at rest
        w, end = self.wheels, HEADER + _BLOCKS * self.wheels
        self._block = {name: slice(HEADER + name * w, HEADER + (name + 1) * w) for name in range(_BLOCKS)}
        self._setpoints = slice(end, end + ticks * w)
        self._jitter = slice(end + ticks * w, end + ticks * w + ticks * (w // 2))
        self._callback = _callback().ctypes

    def set_drive(self, drive, sensor_ticks: int) -> None:
        """Run the lab tier's loop: its :class:`~qbot_lab.sim.drivetrain.DriveTrain`'s encoders, read every
        ``sensor_ticks`` ticks with backlash and jitter, its friction and dead band (the battery comes with
        each :meth:`step`)."""
        self._header[[_LAB, _HOLD, _SENSE_INTERVAL]] = 1.0, sensor_ticks, sensor_ticks * self._period
        self._header[[_FRICTION_VOLTS, _DEAD_ZONE, _HALF_PLAY]] = drive.friction_volts, drive.dead_zone, \
            drive.half_play
        self._header[_BANDED] = 1.0 if (drive.dead_zone or drive.friction_volts) else 0.0
        self._band = drive.dead_zone + drive.friction_volts

    def reset(self, counts: np.ndarray) -> None:
        """After the batch's reset: the constants, zero integrators, speeds and friction, the encoders' ``counts``
        (runs, robots, 2)."""
        u, b, runs = self.userdata, self._block, len(counts)
        u[:, :HEADER] = self._header
        for name, values in zip((_QPOS_ADR, _QVEL_ADR, _CTRL_ADR), self._addresses):
            u[:, b[name]] = values
        u[:, b[_HIGH]], u[:, b[_LOW]] = self._limit, -self._limit
        for name in (_INTEGRAL, _MEASURED, _OFFSET, _ENCODER_SHIFT):
            u[:, b[name]] = 0.0
        u[:, b[_TICK_COUNTS]] = counts.reshape(runs, -1)
        u[:, b[_BAND]], u[:, b[_ENCODER_GAIN]] = self._band, 1.0

    def set_encoders(self, gain: np.ndarray, shift: np.ndarray) -> None:
        """From now on, every encoder reads ``gain`` times its wheel's angle plus ``shift`` (runs, robots, 2; rad):
        :func:`~qbot_lab.sim.control.encoder_reading`."""
        runs = len(self.userdata)
        self.userdata[:, self._block[_ENCODER_GAIN]] = gain.reshape(runs, -1)
        self.userdata[:, self._block[_ENCODER_SHIFT]] = shift.reshape(runs, -1)
        self.userdata[:, _ENCODED] = 1.0

    def setpoints(self, robots: int) -> np.ndarray:
        """The sample's wheel set-points in rad/s, (ticks, runs, robots, 2): a view of the userdata to write
        before :meth:`step`."""
        runs = len(self.userdata)
        view = self.userdata[:, self._setpoints].reshape(runs, self.ticks, robots, 2).transpose(1, 0, 2, 3)
        if not np.shares_memory(view, self.userdata):
            raise RuntimeError("the set-points are not a view of the batch's userdata")
        return view

    def measured(self) -> np.ndarray:
        """The wheel speeds the loop last measured, rad/s (runs, robots, 2)."""
        return self.userdata[:, self._block[_MEASURED]].reshape(len(self.userdata), -1, 2)

    def step(self, tick: int = 0, jitter: np.ndarray | None = None, supply: np.ndarray | None = None) -> None:
        """Run ``ticks`` controller ticks on the set-points written into :meth:`setpoints`, from controller tick
        ``tick`` of the run; in the lab tier with each tick's loop ``jitter`` (ticks, runs, robots) in s and the
        battery's ``supply`` (runs, robots, 1) in V."""
        u = self.userdata
        if jitter is not None:
            runs = len(u)
            u[:, self._jitter] = jitter.transpose(1, 0, 2).reshape(runs, -1)
            supply = np.broadcast_to(supply, (runs, self.wheels // 2, 2)).reshape(runs, -1)
            u[:, self._block[_HIGH]], u[:, self._block[_LOW]] = supply, -supply
        u[:, _FLAG : _TICK0 + 1] = _ACTIVE, 0.0, tick  # (the three first in the header: one write)
        previous = mujoco.get_mjcb_control()
        mujoco.set_mjcb_control(self._callback)
        try:
            self.batch.step(nstep=self.ticks * self.substeps)  # the callback lowers the flag at the last step
        finally:
            mujoco.set_mjcb_control(previous)


@functools.cache
def _measurement():
    """The compiled bodies of :func:`sample_measurement` and :func:`planar_poses` (cached on disk by numba)."""
    import numba

    @numba.njit(inline="always")
    def pose_of(qpos, i, a, pose, sin_part, cos_part):
        """Run i's free joint at a: x and y into pose, the heading's arctan2 arguments into the others."""
        w, x, y, z = qpos[i, a + 3], qpos[i, a + 4], qpos[i, a + 5], qpos[i, a + 6]
        pose[0], pose[1] = qpos[i, a], qpos[i, a + 1]
        sin_part[0] = 2.0 * (w * z + x * y)
        cos_part[0] = 1.0 - 2.0 * (y * y + z * z)

    @numba.njit(cache=True, nogil=True, error_model="numpy")
    def measure(qpos, qvel, exact, counts, previous, block, wheel_adr, root_adr, yaw_adr, to_counts, to_rad, interval,
                half_radius, radius, track, encoded, gain, shift):
        runs, robots = qpos.shape[0], root_adr.shape[0]
        finite = np.isfinite(qpos).all()
        if exact:
            for i in range(runs):
                for j in range(robots):
                    for side in range(2):
                        angle = qpos[i, wheel_adr[j, side]]
                        if encoded:
                            angle = angle * gain[i, j, side] + shift[i, j, side]
                        counts[i, j, side] = np.floor(angle * to_counts)
        for i in range(runs):
            for j in range(robots):
                left = ((counts[i, j, 0] - previous[i, j, 0]) * to_rad) / interval
                right = ((counts[i, j, 1] - previous[i, j, 1]) * to_rad) / interval
                out = block[i, j]
                out[_V] = half_radius * (right + left)
                out[_YAW_RATE] = (radius * (right - left)) / track
                pose_of(qpos, i, root_adr[j], out[_POSE:], out[_SIN:], out[_COS:])
                out[_TRUE_YAW_RATE] = qvel[i, yaw_adr[j]]
        return finite

    @numba.njit(cache=True, nogil=True, error_model="numpy")
    def poses(qpos, root_adr):
        runs, robots = qpos.shape[0], root_adr.shape[0]
        pose, sin_part, cos_part = np.empty((runs, robots, 3)), np.empty((runs, robots)), np.empty((runs, robots))
        for i in range(runs):
            for j in range(robots):
                pose_of(qpos, i, root_adr[j], pose[i, j], sin_part[i, j:], cos_part[i, j:])
        return pose, sin_part, cos_part

    return measure, poses


def sample_measurement(qpos: np.ndarray, qvel: np.ndarray, counts: np.ndarray | None, previous: np.ndarray,
                       wheel_adr: np.ndarray, root_adr: np.ndarray, yaw_adr: np.ndarray, interval: float, geometry,
                       encoder: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, ...]:
    """What the robots measure at a sample, from the batch's ``qpos`` and ``qvel`` (runs, nq / nv).

    The encoder ``counts`` (runs, robots, 2: left, right; None: the exact counts of the wheel angles at
    ``wheel_adr`` (robots, 2), as :func:`~qbot_lab.sim.control.encoder_counts`) against the ``previous``
    sample's give the forward speed (m/s) and turn rate (rad/s) over ``interval`` s (as
    :func:`~qbot_lab.sim.control.counts_to_speed` and the forward kinematics); the free joints at ``root_adr``
    (robots,) give the true poses (:func:`planar_poses`), ``qvel`` at ``yaw_adr`` (robots,) the true turn rates.
    The exact counts are read through faulty encoders' (gain, shift) where ``encoder`` is given. Returns (counts,
    v, yaw_rate, pose, true_yaw_rate, whether every entry of ``qpos`` is finite).
    """
    r, exact = geometry.wheel_radius, counts is None
    if exact:
        counts = np.empty_like(previous)
    block = np.empty(previous.shape[:2] + (_FIELDS,))  # one array a sample, of which the results are views
    gain, shift = encoder if encoder is not None else (previous, previous)  # (unread without an encoder fault)
    # (the constants are arguments: numba's disk cache would not see a change to them in another module)
    finite = _measurement()[0](qpos, qvel, exact, counts, previous, block, wheel_adr, root_adr, yaw_adr,
                               COUNTS_PER_RAD, RAD_PER_COUNT, interval, 0.5 * r, r, geometry.track,
                               encoder is not None, gain, shift)
    pose = block[..., _POSE : _POSE + 3]
    np.arctan2(block[..., _SIN], block[..., _COS], out=pose[..., 2])  # numpy's: its last bit may differ from libm's
    return counts, block[..., _V], block[..., _YAW_RATE], pose, block[..., _TRUE_YAW_RATE], finite


def planar_poses(qpos: np.ndarray, root_adr: np.ndarray) -> np.ndarray:
    """True planar poses (runs, robots, 3: x, y in m, heading in rad) of the free joints whose positions start at
    ``root_adr`` (robots,) in ``qpos`` (runs, nq)."""
    pose, sin_part, cos_part = _measurement()[1](qpos, root_adr)
    np.arctan2(sin_part, cos_part, out=pose[..., 2])  # numpy's: its last bit may differ from libm's
    return pose
