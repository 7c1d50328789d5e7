"""The platoon (4.5)-(4.6) composed with python-control, its fault inputs (4.7)-(4.8), and the model-based
transmissibility operators (5.7), (5.8), (5.17).

Vehicle k's cruise control tracks the speed it receives, ``r_k = v_{k-1} + d_k`` (``r_1 = v*``): ``d_k`` is the
fault input of the link into vehicle k (FDI, or a delay written additively as in (4.4)). ``m_k`` is a
force-like input inside vehicle k's speed equation: the direction along which a motor-constant fault (4.1)
enters, to first order. ``interconnect`` joins the blocks, so A is block lower bidiagonal with B_k C_{k-1} below
the diagonal, as (4.5).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from qbot_lab.cav.parameters import TABLE1, Table1
from qbot_lab.cav.vehicles import Vehicle, vehicle

__all__ = ["Platoon", "fault_input"]


#: Where each fault class enters the platoon: ``d_k`` on the link into vehicle k (4.2, 4.3), ``m_k`` inside it (4.1).
FAULT_INPUTS = {"fdi": "d", "delay": "d", "motor": "m"}


def fault_input(label: str, vehicle_index: int) -> str:
    """The platoon input of a fault class at vehicle ``vehicle_index`` (1-based): ``d_k`` or ``m_k``."""
    if label not in FAULT_INPUTS:
        raise ValueError(f"no fault input for class {label!r}")
    return f"{FAULT_INPUTS[label]}{vehicle_index}"


class Platoon:
    """The composed platoon. ``system``: python-control ``StateSpace`` with inputs ``vstar``, ``d2..dn``,
    ``m1..mn`` and outputs ``v1..vn``; ``vehicles``: the blocks; ``blocks[k]``: vehicle k+1's state slice."""

    def __init__(self, models: Sequence[int] = (1, 2, 1, 3, 2), p: Table1 = TABLE1):
        import control

        self.models, self.params = tuple(models), p
        self.vehicles: list[Vehicle] = [vehicle(m, p) for m in self.models]
        n = len(self.models)
        parts = []
        for k, car in enumerate(self.vehicles, start=1):
            speed = list(car.states).index("v")
            B = np.column_stack([car.B, np.eye(3)[speed]])  # reference, then the force-like motor input
            reference = "vstar" if k == 1 else f"r{k}"
            parts.append(control.ss(car.A, B, car.C.reshape(1, -1), 0.0, name=f"vehicle{k}",
                                    inputs=[reference, f"m{k}"], outputs=f"v{k}",
                                    states=list(car.states)))
        sums = [control.summing_junction(inputs=[f"v{k - 1}", f"d{k}"], output=f"r{k}", name=f"link{k}")
                for k in range(2, n + 1)]
        inputs = ["vstar", *(f"d{k}" for k in range(2, n + 1)), *(f"m{k}" for k in range(1, n + 1))]
        self.system = control.interconnect(
            [*parts, *sums], inplist=inputs,
            inputs=inputs, outlist=[f"v{k}" for k in range(1, n + 1)], outputs=[f"v{k}" for k in range(1, n + 1)],
            name="platoon", check_unused=False)
        self.blocks = [slice(3 * k, 3 * k + 3) for k in range(n)]

    @property
    def size(self) -> int:
        return len(self.models)

    def poles(self) -> np.ndarray:
        """Eigenvalues of the composed A (1/s)."""
        return np.linalg.eigvals(self.system.A)

    def _response(self, omega: np.ndarray, outputs: Sequence[str], inputs: Sequence[str]) -> np.ndarray:
        """Frequency response of the chosen outputs to the chosen inputs, (len(outputs), len(inputs), W)."""
        sys = self.system
        rows = [sys.output_labels.index(o) for o in outputs]
        cols = [sys.input_labels.index(i) for i in inputs]
        full = sys.frequency_response(np.asarray(omega, dtype=float)).complex  # (outputs, inputs, W)
        return full[np.ix_(rows, cols)]

    def transmissibility(self, target: int, fault: str, omega: np.ndarray,
                         pseudo_inputs: Sequence[int] | None = None) -> np.ndarray:
        """T_j(j omega) of (5.17) for vehicle ``target``'s speed from its neighbours' (``pseudo_inputs``, default
        (target - 1, target + 1)), with the platoon excited by v* and fault input ``fault`` (e.g. ``"d3"``):
        Gamma_o Gamma_i^{-1}, evaluated numerically. Shape (len(pseudo_inputs), W)."""
        pseudo = list(pseudo_inputs or (target - 1, target + 1))
        inputs = ["vstar", fault]
        if len(pseudo) != len(inputs):
            raise ValueError(f"{len(pseudo)} pseudo inputs for {len(inputs)} excitations: Gamma_i is not square")
        gamma_i = self._response(omega, [f"v{k}" for k in pseudo], inputs)  # (2, 2, W)
        gamma_o = self._response(omega, [f"v{target}"], inputs)  # (1, 2, W)
        if np.min(np.abs(np.linalg.det(gamma_i.transpose(2, 0, 1)))) < 1e-12 * np.max(np.abs(gamma_i)) ** 2:
            raise ValueError(f"fault input {fault} does not reach vehicle {target}'s pseudo inputs "
                             f"{pseudo}: Gamma_i is singular and the operator is not unique")
        return np.einsum("aiw,iow->aow", gamma_o, np.linalg.inv(gamma_i.transpose(2, 0, 1)).transpose(1, 2, 0))[0]

    def follower_response(self, target: int, omega: np.ndarray) -> np.ndarray:
        """G_k(j omega): vehicle ``target``'s closed loop from the speed it receives to its speed."""
        system = self.vehicles[target - 1].system("g")
        return system.frequency_response(np.asarray(omega, float), squeeze=False).complex[0, 0]
