"""The three CAV models of Section 3, each closed with its PI cruise control (3.4), as python-control systems
from the desired speed v* (m/s) to the speed v (m/s).

Each model is built from its physical equations, states named:

* model 1 (3.1), time-lag filter: ``v``, actual acceleration ``a``, PI integrator ``z``;
  ``a' = (u - a) / tau``, ``u = kp (v* - v) + ki z``;
* model 2 (Fig. 2), electric powertrain as a bond graph: motor current ``i``, speed ``v``, integrator ``z``;
  ``L i' = V - R i - C v / (G r)`` (the gyrator's back-EMF), ``(1 + eta) v' = C i / (G r M) - F v`` (torque at
  the wheel, reflected shaft inertia eta = S / (G r)^2 / M, friction), motor voltage ``V = kp (v* - v) + ki z``;
* model 3 (3.2)-(3.3), leader-follower: spacing ``h``, speed ``v``, integrator ``z``;
  ``h' = u - v``, ``v' = sigma f' h - (sigma + nu) v + nu u``.

Their characteristic polynomials are the paper's s^3 + alpha s^2 + beta s + gamma (:func:`paper_coefficients`,
with the readings of :mod:`.parameters`). The paper's companion form (4.5) keeps a first-order numerator
``epsilon s + gamma``; model 3's closed loop has the second-order numerator (nu s + sigma f')(kp s + ki), whose
s^2 term that form drops: we simulate the physical model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qbot_lab.cav.parameters import TABLE1, Table1

__all__ = ["Vehicle", "vehicle", "paper_coefficients", "transfer_function"]


@dataclass(frozen=True)
class Vehicle:
    """A closed-loop vehicle: x' = A x + B v*, v = C x; ``dA_dC`` is dA/d(motor constant) (model 2, else 0),
    ``motor_constant`` the nominal C it was built with (N m/A)."""

    model: int
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    dA_dC: np.ndarray
    motor_constant: float
    states: tuple[str, str, str]

    def system(self, name: str, inputs: str | list[str] = "r", output: str = "v"):
        """The vehicle as a python-control ``StateSpace`` with named signals."""
        import control

        return control.ss(self.A, self.B.reshape(-1, 1), self.C.reshape(1, -1), 0.0, name=name, inputs=inputs,
                          outputs=output, states=[f"{name}.{s}" for s in self.states])


def vehicle(model: int, p: Table1 = TABLE1) -> Vehicle:
    """Closed-loop model 1, 2 or 3 with the parameters ``p``."""
    kp, ki = p.kp[model - 1], p.ki[model - 1]
    zero = np.zeros((3, 3))
    if model == 1:
        t = p.tau
        A = np.array([[0.0, 1.0, 0.0], [-kp / t, -1.0 / t, ki / t], [-1.0, 0.0, 0.0]])
        return Vehicle(1, A, np.array([0.0, kp / t, 1.0]), np.array([1.0, 0.0, 0.0]), zero, 0.0, ("v", "a", "z"))
    if model == 2:
        L, R, gr, eta = p.inductance, p.resistance, p.transmission * p.wheel_radius, p.eta
        dA = np.array([[0.0, -1.0 / (gr * L), 0.0], [1.0 / (gr * p.mass * (1 + eta)), 0.0, 0.0], [0.0, 0.0, 0.0]])
        A = np.array([[-R / L, -kp / L, ki / L], [0.0, -p.friction / (1 + eta), 0.0], [0.0, -1.0, 0.0]])
        A = A + p.motor_constant * dA
        return Vehicle(2, A, np.array([kp / L, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]), dA, p.motor_constant,
                       ("i", "v", "z"))
    if model == 3:
        s, nu, f = p.headway_gain, p.relative_velocity_gain, p.range_slope
        A = np.array([[0.0, -kp - 1.0, ki], [s * f, -(s + nu) - nu * kp, nu * ki], [0.0, -1.0, 0.0]])
        return Vehicle(3, A, np.array([kp, nu * kp, 1.0]), np.array([0.0, 1.0, 0.0]), zero, 0.0, ("h", "v", "z"))
    raise ValueError(f"no CAV model {model!r}; the paper has models 1, 2 and 3")


def paper_coefficients(model: int, p: Table1 = TABLE1) -> tuple[float, float, float, float]:
    """(alpha, beta, gamma, epsilon) of (4.5) for a model, from the paper's formulas as we read them."""
    kp, ki = p.kp[model - 1], p.ki[model - 1]
    if model == 1:
        return 1 / p.tau, kp / p.tau, ki / p.tau, kp / p.tau
    if model == 2:
        L, eta = p.inductance, p.eta
        kappa = 1 / (L * (eta + 1))
        zeta = p.motor_constant / (p.transmission * p.wheel_radius * p.mass)
        alpha = kappa * p.resistance * (eta + 1 + p.friction * L / p.resistance)
        beta = kappa * (p.motor_constant**2 * eta / p.shaft_inertia + p.resistance * p.friction + zeta * kp)
        return alpha, beta, kappa * zeta * ki, kappa * zeta * kp
    s, nu, f = p.headway_gain, p.relative_velocity_gain, p.range_slope
    epsilon = f * s * kp + nu * ki
    return s + nu + nu * kp, s * f + epsilon, s * ki * f, epsilon


def transfer_function(model: int, p: Table1 = TABLE1):
    """The closed loop v / v* as a python-control ``TransferFunction``, written from the model's equations."""
    import control

    alpha, beta, gamma, epsilon = paper_coefficients(model, p)
    den = [1.0, alpha, beta, gamma]
    kp, ki = p.kp[model - 1], p.ki[model - 1]
    if model == 3:
        s, nu, f = p.headway_gain, p.relative_velocity_gain, p.range_slope
        num = np.polymul([nu, s * f], [kp, ki])
    else:
        num = [epsilon, gamma]
    return control.tf(num, den)
