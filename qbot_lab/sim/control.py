"""The QBot 2e's own control: inverse kinematics, the PI wheel-speed loop, and the wheel encoders.

All functions are vectorised: arrays may carry any leading shape (runs, robots) before the wheel axis,
whose last entry order is (left, right).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the encoders' constants are read by modules that do not load MuJoCo
    from qbot_lab.sim.scene import RobotGeometry

__all__ = [
    "COUNTS_PER_WHEEL_TURN",
    "COUNTS_PER_RAD",
    "RAD_PER_COUNT",
    "wheel_setpoints",
    "encoder_counts",
    "encoder_reading",
    "counts_to_speed",
    "WheelSpeedPI",
]

#: Encoder ticks per wheel turn: 52 ticks per motor turn times the 6545/132 gearbox (kobuki conversions.rst).
COUNTS_PER_WHEEL_TURN = 52 * 6545 / 132
#: Encoder counts per radian of wheel turn, and radians per count (the doubles every encoder model uses).
COUNTS_PER_RAD, RAD_PER_COUNT = COUNTS_PER_WHEEL_TURN / (2.0 * np.pi), 2.0 * np.pi / COUNTS_PER_WHEEL_TURN


_SIDES = np.array((-1.0, 1.0))  # left, right: the signs of half the track's speed difference


def wheel_setpoints(geometry: RobotGeometry, v: np.ndarray, omega: np.ndarray, out: np.ndarray | None = None
                    ) -> np.ndarray:
    """Inverse kinematics: wheel speeds (left, right) in rad/s for forward speed ``v`` (m/s) and turn rate
    ``omega`` (rad/s, positive counter-clockwise). Returns shape ``broadcast(v, omega).shape + (2,)``, written
    into ``out`` if given (of a shape both broadcast to)."""
    half = 0.5 * geometry.track * (omega if isinstance(omega, float) else np.asarray(omega, dtype=float))
    v = np.asarray(v, dtype=float)
    if out is None:
        out = np.empty(np.broadcast_shapes(v.shape, np.shape(half)) + (2,))
    # v - half and v + half in one operation: IEEE subtraction is the addition of the negation, bit for bit
    sides = np.array((-half, half)) if isinstance(half, float) else np.multiply.outer(half, _SIDES)
    np.add(v[..., None], sides, out=out)
    return np.divide(out, geometry.wheel_radius, out=out)


def encoder_counts(wheel_angle: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Quantised encoder counts for wheel angles in rad (floor, as an incremental counter accumulates); written
    into ``out`` if given."""
    counts = np.multiply(wheel_angle, COUNTS_PER_RAD, out=out)
    return np.floor(counts, out=counts)


def encoder_reading(wheel_angle: np.ndarray, gain: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """The angle in rad a faulty encoder counts for wheel angles in rad: ``gain`` times the angle plus ``shift``
    (an encoder that loses counts, gain below 1, or miscounts them; the shift keeps its count continuous where
    the gain changes)."""
    return wheel_angle * gain + shift


def counts_to_speed(delta_counts: np.ndarray, interval: float, out: np.ndarray | None = None) -> np.ndarray:
    """Wheel speed in rad/s from a count difference over ``interval`` s; written into ``out`` if given (which
    may be ``delta_counts`` itself)."""
    speed = np.multiply(delta_counts, RAD_PER_COUNT, out=out)
    return np.divide(speed, interval, out=speed)


class WheelSpeedPI:
    """PI wheel-speed loop on motor voltage, with anti-windup by back-calculation.

    ``u = kp * e + I``, ``I <- I + ki * e * dt``; when ``u`` exceeds the supply ``voltage_limit`` it is clamped
    and the integrator is reset to the value that makes the unclamped output equal the clamp, so it never
    winds up.

    Parameters
    ----------
    kp : float
        Proportional gain in V per rad/s.
    ki : float
        Integral gain in V per rad.
    dt : float
        Controller period in s.
    voltage_limit : float
        Supply voltage in V; the output lies in ``[-voltage_limit, voltage_limit]``.
    shape : tuple of int
        Shape of the state: ``(runs, robots, 2)``.
    """

    def __init__(self, kp: float, ki: float, dt: float, voltage_limit: float, shape: tuple[int, ...]):
        self.kp, self.ki, self.dt = kp, ki, dt
        self.voltage_limit = voltage_limit
        self.integral = np.zeros(shape)
        # the step's intermediate arrays, written in place (the loop runs at every controller tick)
        self._error, self._proportional, self._raw = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self._clamped = np.zeros(shape, dtype=bool)

    @property
    def voltage_limit(self) -> np.ndarray:
        """Supply voltage in V (a scalar, or one per wheel)."""
        return self._high

    @voltage_limit.setter
    def voltage_limit(self, value) -> None:
        self._high = np.asarray(value, dtype=float)
        self._low = -self._high

    def reset(self) -> None:
        """Zero the integrators."""
        self.integral[...] = 0.0

    def __call__(self, setpoint: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """Motor voltage in V for wheel-speed set-points and measurements in rad/s (a new array)."""
        error, proportional, raw = self._error, self._proportional, self._raw
        np.subtract(setpoint, measured, out=error)
        self.integral += (self.ki * self.dt) * error
        np.multiply(self.kp, error, out=proportional)
        np.add(proportional, self.integral, out=raw)
        voltage = np.maximum(raw, self._low)  # np.clip's order: the lower bound, then the upper
        np.minimum(voltage, self._high, out=voltage)
        np.not_equal(voltage, raw, out=self._clamped)
        np.subtract(voltage, proportional, out=self.integral, where=self._clamped)
        return voltage
