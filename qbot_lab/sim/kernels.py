"""The testbed's innermost loops, compiled with numba: the design tier's wheel loop inside MuJoCo's step, and the
measurement at the end of each sample.

:class:`WheelKernel`: :class:`~qbot_lab.sim.testbed.Testbed` steps every run's 10 controller ticks of a sample
(two physics steps each) in one ``Batch.step`` call. At the first physics step of each tick MuJoCo calls
``mjcb_control``, here a numba ``cfunc``, which does what ``Testbed._advance_design`` does in numpy, operation for
operation (so the bits are the same): read the wheel angles, quantise them to encoder counts, take the speed from
the difference over the tick, run the PI loop with its clamp and back-calculation, and write the motor voltages.
Its state (the integrators, the last tick's counts) and the sample's set-points live in each run's
``mjData.userdata``, which the batch keeps with the rest of the state, so any number of threads gives the same
bits. The callback is installed only for the duration of :meth:`WheelKernel.step` and does nothing unless the
userdata's flag holds its mark (set by :meth:`WheelKernel.step`, cleared by the callback at the call's last
step). ``mjData``'s layout is MuJoCo's build's own: the offsets of its ``qpos``, ``ctrl`` and ``userdata``
pointers are found once per process by looking for the addresses of a fresh ``MjData``'s arrays in its struct
(:func:`data_offsets`).

:func:`sample_measurement`: the measurement at each sample (the encoders' counts and speeds, the true poses and
turn rates) in one call instead of some twenty numpy operations, in the numpy version's order of operations.
"""

from __future__ import annotations

import ctypes
import functools
import math

import mujoco
import numpy as np

__all__ = ["HEADER", "WheelKernel", "data_offsets", "planar_poses", "sample_measurement", "userdata_size"]

# userdata layout (float64): the header, then six blocks of one entry per wheel, then the sample's set-points
# (ticks x wheels)
_FLAG, _STEP, _SUBSTEPS, _TICKS, _WHEELS, _KP, _KIDT, _PERIOD, _TO_COUNTS, _TO_RAD, _NQ, _NU = range(12)
HEADER = 12
_QPOS_ADR, _CTRL_ADR, _HIGH, _LOW, _INTEGRAL, _TICK_COUNTS = range(6)
_BLOCKS = 6
_ACTIVE = 334599.0  # the flag's mark while a step runs the loop: no stray value of another model's userdata


def userdata_size(wheels: int, ticks: int) -> int:
    """Doubles of userdata a model needs for ``wheels`` wheels and ``ticks`` controller ticks a sample."""
    return HEADER + _BLOCKS * wheels + ticks * wheels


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
        u = numba.carray(as_pointer(address), HEADER + _BLOCKS * wheels + ticks * wheels, np.float64)
        qpos = numba.carray(as_pointer(fields[qpos_offset // 8]), int(u[_NQ]), np.float64)
        ctrl = numba.carray(as_pointer(fields[ctrl_offset // 8]), int(u[_NU]), np.float64)
        kp, kidt, period, to_counts, to_rad = u[_KP], u[_KIDT], u[_PERIOD], u[_TO_COUNTS], u[_TO_RAD]
        setpoints = HEADER + _BLOCKS * wheels + (step // substeps) * wheels
        for w in range(wheels):
            # encoder_counts, counts_to_speed, then WheelSpeedPI.__call__, in their order of operations
            counts = math.floor(qpos[int(u[HEADER + _QPOS_ADR * wheels + w])] * to_counts)
            previous = HEADER + _TICK_COUNTS * wheels + w
            measured = ((counts - u[previous]) * to_rad) / period
            u[previous] = counts
            integral = HEADER + _INTEGRAL * wheels + w
            error = u[setpoints + w] - measured
            u[integral] = u[integral] + kidt * error
            proportional = kp * error
            raw = proportional + u[integral]
            voltage = max(raw, u[HEADER + _LOW * wheels + w])
            voltage = min(voltage, u[HEADER + _HIGH * wheels + w])
            if voltage != raw:
                u[integral] = voltage - proportional
            ctrl[int(u[HEADER + _CTRL_ADR * wheels + w])] = voltage

    return control


class WheelKernel:
    """The compiled wheel loop of a batch whose model has :func:`userdata_size` doubles of userdata.

    Parameters
    ----------
    batch : mujoco.batch.Batch
        The runs.
    qpos_adr, ctrl_adr : ndarray of int, shape (robots, 2)
        Each wheel's joint angle in ``qpos`` and its motor's index in ``ctrl``.
    voltage_limit : ndarray, shape (robots, 2)
        Supply voltage per wheel in V.
    kp, ki : float
        PI gains in V per rad/s and V per rad.
    period : float
        Controller period in s.
    substeps, ticks : int
        Physics steps per controller tick, controller ticks per :meth:`step`.
    """

    def __init__(self, batch, qpos_adr: np.ndarray, ctrl_adr: np.ndarray, voltage_limit: np.ndarray, kp: float,
                 ki: float, period: float, substeps: int, ticks: int):
        from qbot_lab.sim.control import COUNTS_PER_WHEEL_TURN

        self.batch, self.ticks, self.substeps = batch, ticks, substeps
        self.wheels = qpos_adr.size
        self.userdata = batch.bind("userdata")
        if self.userdata.shape[1] < userdata_size(self.wheels, ticks):
            raise ValueError(f"the model has {self.userdata.shape[1]} doubles of userdata; the wheel loop needs "
                             f"{userdata_size(self.wheels, ticks)}")
        header = np.zeros(HEADER)
        header[[_SUBSTEPS, _TICKS, _WHEELS, _NQ, _NU]] = substeps, ticks, self.wheels, batch.model.nq, batch.model.nu
        # the constants as the numpy loop computes them (the same doubles)
        header[[_KP, _KIDT, _PERIOD]] = kp, ki * period, period
        header[[_TO_COUNTS, _TO_RAD]] = COUNTS_PER_WHEEL_TURN / (2.0 * np.pi), 2.0 * np.pi / COUNTS_PER_WHEEL_TURN
        limit = np.asarray(voltage_limit, dtype=float).ravel()
        blocks = {_QPOS_ADR: qpos_adr.ravel(), _CTRL_ADR: ctrl_adr.ravel(), _HIGH: limit, _LOW: -limit}
        self._constant = np.concatenate([header] + [blocks[k] for k in sorted(blocks)])
        self._state = slice(len(self._constant), len(self._constant) + 2 * self.wheels)  # integrals, tick counts
        self._setpoints = slice(self._state.stop, self._state.stop + ticks * self.wheels)
        self._callback = _callback().ctypes

    def reset(self, counts: np.ndarray) -> None:
        """After the batch's reset: the constants, zero integrators and the encoders' ``counts`` (runs, robots, 2)."""
        self.userdata[:, : len(self._constant)] = self._constant
        self.userdata[:, self._state] = np.concatenate([np.zeros((len(counts), self.wheels)),
                                                        counts.reshape(len(counts), -1)], axis=1)

    def setpoints(self, robots: int) -> np.ndarray:
        """The sample's wheel set-points in rad/s, (ticks, runs, robots, 2): a view of the userdata to write
        before :meth:`step`."""
        runs = len(self.userdata)
        view = self.userdata[:, self._setpoints].reshape(runs, self.ticks, robots, 2).transpose(1, 0, 2, 3)
        if not np.shares_memory(view, self.userdata):
            raise RuntimeError("the set-points are not a view of the batch's userdata")
        return view

    def step(self) -> None:
        """Run ``ticks`` controller ticks on the set-points written into :meth:`setpoints`."""
        self.userdata[:, _FLAG : _STEP + 1] = (_ACTIVE, 0.0)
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
    def measure(qpos, qvel, counts, previous, wheel_adr, root_adr, yaw_adr, to_counts, to_rad, interval, half_radius,
                radius, track):
        runs, robots = qpos.shape[0], root_adr.shape[0]
        finite = np.isfinite(qpos).all()
        if counts is None:
            counts = np.empty((runs, robots, 2))
            for i in range(runs):
                for j in range(robots):
                    for side in range(2):
                        counts[i, j, side] = np.floor(qpos[i, wheel_adr[j, side]] * to_counts)
        v, yaw_rate, true_yaw_rate = np.empty((runs, robots)), np.empty((runs, robots)), np.empty((runs, robots))
        pose, sin_part, cos_part = np.empty((runs, robots, 3)), np.empty((runs, robots)), np.empty((runs, robots))
        for i in range(runs):
            for j in range(robots):
                left = ((counts[i, j, 0] - previous[i, j, 0]) * to_rad) / interval
                right = ((counts[i, j, 1] - previous[i, j, 1]) * to_rad) / interval
                v[i, j] = half_radius * (right + left)
                yaw_rate[i, j] = (radius * (right - left)) / track
                pose_of(qpos, i, root_adr[j], pose[i, j], sin_part[i, j:], cos_part[i, j:])
                true_yaw_rate[i, j] = qvel[i, yaw_adr[j]]
        return counts, v, yaw_rate, pose, sin_part, cos_part, true_yaw_rate, finite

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
                       wheel_adr: np.ndarray, root_adr: np.ndarray, yaw_adr: np.ndarray, interval: float, geometry
                       ) -> tuple[np.ndarray, ...]:
    """What the robots measure at a sample, from the batch's ``qpos`` and ``qvel`` (runs, nq / nv).

    The encoder ``counts`` (runs, robots, 2: left, right; None: the exact counts of the wheel angles at
    ``wheel_adr`` (robots, 2), as :func:`~qbot_lab.sim.control.encoder_counts`) against the ``previous``
    sample's give the forward speed (m/s) and turn rate (rad/s) over ``interval`` s (as
    :func:`~qbot_lab.sim.control.counts_to_speed` and the forward kinematics); the free joints at ``root_adr``
    (robots,) give the true poses (:func:`planar_poses`), ``qvel`` at ``yaw_adr`` (robots,) the true turn rates.
    Returns (counts, v, yaw_rate, pose, true_yaw_rate, whether every entry of ``qpos`` is finite).
    """
    from qbot_lab.sim.control import COUNTS_PER_WHEEL_TURN

    r = geometry.wheel_radius
    counts, v, yaw_rate, pose, sin_part, cos_part, true_yaw_rate, finite = _measurement()[0](
        qpos, qvel, counts, previous, wheel_adr, root_adr, yaw_adr, COUNTS_PER_WHEEL_TURN / (2.0 * np.pi),
        2.0 * np.pi / COUNTS_PER_WHEEL_TURN, interval, 0.5 * r, r, geometry.track)
    np.arctan2(sin_part, cos_part, out=pose[..., 2])  # numpy's: its last bit may differ from libm's
    return counts, v, yaw_rate, pose, true_yaw_rate, bool(finite)


def planar_poses(qpos: np.ndarray, root_adr: np.ndarray) -> np.ndarray:
    """True planar poses (runs, robots, 3: x, y in m, heading in rad) of the free joints whose positions start at
    ``root_adr`` (robots,) in ``qpos`` (runs, nq)."""
    pose, sin_part, cos_part = _measurement()[1](qpos, root_adr)
    np.arctan2(sin_part, cos_part, out=pose[..., 2])  # numpy's: its last bit may differ from libm's
    return pose
