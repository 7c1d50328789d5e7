"""The lab tier's drive train inside the wheel loop: encoder reads with backlash and loop jitter, the battery
as the loop's supply, and the motor driver's dead band. Vectorised over (runs, robots, wheels).

The design tier never builds one: its loop reads exact encoder counts and drives a fixed supply.
"""

from __future__ import annotations

import numpy as np

from qbot_lab.sim.control import COUNTS_PER_RAD, encoder_reading
from qbot_lab.sim.lab import LabConfig

__all__ = ["DriveTrain"]


class DriveTrain:
    """Drive-train friction, backlash, loop jitter, battery and dead band for ``shape = (runs, robots, 2)``
    wheels.

    The gear train's Coulomb friction acts in the voltage domain, where it is exactly equivalent for a turning
    wheel: a friction torque ``T`` at the wheel is the voltage ``T R / (K n)`` lost from the command, against
    the wheel's measured motion; a wheel the encoders see at rest stays at rest until the command exceeds that
    voltage (stiction), on top of the driver's dead band. (MuJoCo's ``frictionloss`` would do the same as a
    constraint, at about 12 % more physics time per step.)

    Parameters
    ----------
    lab : LabConfig
        The departures (drive_friction, backlash, dead_zone, discharge, internal_resistance).
    shape : tuple of int
        ``(runs, robots, 2)``.
    supply : ndarray, shape (runs, robots, 2)
        Supply voltage at t = 0 in V (the battery, or the actuators' control range).
    jitter : ndarray, shape (ticks, runs, robots)
        Each tick's wake-up latency in s.
    motor : tuple of float
        The nominal motor's constant K (N m/A, = V s/rad), gear ratio n and winding resistance R (ohm).
    """

    def __init__(self, lab: LabConfig, shape: tuple[int, ...], supply: np.ndarray, jitter: np.ndarray,
                 motor: tuple[float, float, float]):
        constant, gear, resistance = motor
        self.back_emf, self.winding = constant * gear, resistance
        self.friction_volts = lab.drive_friction * resistance / (constant * gear)
        self.half_play = 0.5 * lab.backlash
        self.dead_zone = lab.dead_zone
        self.discharge = lab.discharge
        self.resistance = lab.internal_resistance
        self.supply0 = supply
        # (ticks + 1, runs, robots, 1): both wheels of a robot read together; the last read is at the run's end
        self.jitter = np.concatenate([jitter, jitter[-1:]])[..., None]
        self.voltage = np.zeros(shape)  # the last motor voltage
        self.reset()

    def reset(self) -> None:
        """Wheels at rest against no side of their gear gap."""
        self.voltage[...] = 0.0
        self._offset = 0.0  # friction voltage against the measured motion
        # at rest, what a command must exceed to move the wheel (None: nothing to exceed)
        self._band = (self.dead_zone + self.friction_volts) if (self.dead_zone or self.friction_volts) else None

    def counts(self, tick: int, angle: np.ndarray, speed: np.ndarray,
               encoder: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Encoder counts the loop reads at ``tick``: the motor-side angle (wheel angle plus backlash play),
        ``jitter`` s later than the tick, from wheel angles (rad) and speeds (rad/s); through faulty encoders'
        (gain, shift) where ``encoder`` is given (:func:`~qbot_lab.sim.control.encoder_reading`)."""
        late = angle + speed * self.jitter[tick]
        if self.half_play:  # the motor sits against the side of the gap its voltage pushes it to (mid-gap at 0 V)
            late += self.half_play * np.sign(self.voltage)
        if encoder is not None:
            late = encoder_reading(late, *encoder)
        late *= COUNTS_PER_RAD
        return np.floor(late, out=late)

    def sense(self, wheel_speed: np.ndarray) -> None:
        """Take the wheel speeds (rad/s) of a sensor packet: where friction acts until the next one."""
        if self.friction_volts:
            self._offset = self.friction_volts * np.sign(wheel_speed)
            self._band = (self.dead_zone + self.friction_volts) - np.abs(self._offset)

    def supply(self, time: float, wheel_speed: np.ndarray) -> np.ndarray:
        """The loop's voltage limit in V at ``time`` s: the battery's voltage, less its sag under the current
        the motors draw at the last voltage and the measured ``wheel_speed`` (rad/s, runs x robots x 2)."""
        supply = self.supply0 - self.discharge * time if self.discharge else self.supply0
        if self.resistance:
            current = np.abs(self.voltage - self.back_emf * wheel_speed).sum(axis=-1, keepdims=True) / self.winding
            supply = supply - self.resistance * current
        return supply

    def drive(self, command: np.ndarray) -> np.ndarray:
        """The voltage that turns the motor for the loop's ``command`` (V): zero inside the dead band (or under
        the stiction of a wheel at rest), less the friction voltage of a turning one."""
        if self._band is not None:
            voltage = (command - self._offset) * (np.abs(command) >= self._band)
        else:
            voltage = command
        self.voltage = voltage
        return voltage
