"""Table 1 of the paper, as we read it. The table is garbled in places; each reading is stated beside its value.

* tau, 0.5 s: time-lag constant of model 1 (3.1).
* R, 18 mOhm: motor resistance, 0.018 ohm.
* I, 252 uH: motor inductance L = 252e-6 H (the table calls it I; the formulas of (4.5) call it L).
* C, 0.26 "rad/s A": motor constant 0.26 N m/A = V s/rad (torque per ampere, back-EMF per rad/s); the unit is
  garbled.
* S, 0.2 kg m^2: motor shaft moment of inertia.
* G, 0.2: transmission ratio, vehicle speed v = G r omega_motor (so the reflected inertia is S / (G r)^2, as in
  the paper's eta = S / (G^2 r^2 M)).
* r, 0.3 m: wheel radius. M, 1478 kg: gross mass.
* F, 0.6: friction coefficient per unit mass (1/s), friction force F M v: the unit alpha's formula needs
  (alpha = R/L + F/(1 + eta)).
* sigma, 0.01 1/s: headway gain of model 3 (3.3). nu, 0.28 1/s: relative velocity gain (the table reuses v_i).
* f(h*), printed "0.1.389": the range policy's slope f'(h*) = 1.389 1/s, read as 1.389 with a stray "0."; only a
  slope enters the linearised (3.3) and the paper's alpha..gamma of model 3.
* k_p = 0.75, 2.5, 0.75 and k_i = 0.01, 0.6, 0.25: PI gains of models 1, 2, 3 (3.4); model 2's act on the
  motor voltage (V per m/s, V per m).

Model 1's gamma is printed as k_P1 / tau; the closed loop of (3.1) with (3.4) has gamma = k_I1 / tau (we use that).
Model 2's beta is printed with a bare F; the product of its electrical and mechanical poles gives R F / (L (1 + eta)).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Table1", "TABLE1"]


@dataclass(frozen=True)
class Table1:
    """The platoon's parameters (SI units; see the module docstring for every reading)."""

    tau: float = 0.5
    resistance: float = 0.018
    inductance: float = 252e-6
    motor_constant: float = 0.26
    shaft_inertia: float = 0.2
    transmission: float = 0.2
    wheel_radius: float = 0.3
    mass: float = 1478.0
    friction: float = 0.6
    headway_gain: float = 0.01
    relative_velocity_gain: float = 0.28
    range_slope: float = 1.389
    kp: tuple[float, float, float] = (0.75, 2.5, 0.75)
    ki: tuple[float, float, float] = (0.01, 0.6, 0.25)

    @property
    def eta(self) -> float:
        """Reflected shaft inertia over vehicle mass, S / (G^2 r^2 M)."""
        return self.shaft_inertia / (self.transmission**2 * self.wheel_radius**2 * self.mass)


TABLE1 = Table1()
