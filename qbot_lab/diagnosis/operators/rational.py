"""Transmissibility operators identified as rational (IIR) models: a signal simulated from others through
fitted transfer functions with a common denominator,

    A(q) z(k) = sum_m B_m(q) y_m(k),   A(q) = 1 + a_1 q^-1 + .. + a_na q^-na,   B_m(q) = b_m0 + .. + b_m,nb q^-nb

where the FIR operators of :mod:`~qbot_lab.diagnosis.operators.fir` need as many taps as a relation's
slowest mode is long (the CAV platoon's model-2 cars: 17 s, beyond a 20 s FIR's reach), a rational operator
holds it with ``na`` poles. It is the form of the model-based transmissibility itself (paper (5.17): a ratio of
the vehicles' transfer functions). The coefficients come from the equation-error least squares (ARX) on the
training runs; the estimate is the simulated output (zero initial state: the platoon starts at rest), so the
residual is the output error.

A delay-aware operator realigns ``lag_input`` by the lag, per run, that makes its residual smallest: searched
over the lags its own training runs showed (:meth:`RationalTransmissibility.learn_lags`). A relation that a
fault leaves unchanged (a message delayed or falsified) is fitted where the link is healthy, and the lag then
picks out the delay alone.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from qbot_lab.blas import serial
from qbot_lab.diagnosis.operators.fir import check_runs, searched_lags, shift, signal, windowed_norm
from qbot_lab.errors import QbotLabError, UnstableFitError
from qbot_lab.runs import Run

__all__ = ["RationalTransmissibility"]


class RationalTransmissibility:
    """A rational transmissibility operator (module docstring), fitted by least squares.

    Parameters
    ----------
    output : str
        The pseudo output, e.g. ``"v5"``.
    inputs : sequence of str
        The pseudo inputs, e.g. ``("v4",)``.
    na, nb : int
        Poles (denominator order) and numerator order per input, in samples.
    lag_input : str, optional
        Delay-aware operator: this input is realigned, per run, by the lag (samples) that minimises the residual.
    max_lag : int
        Longest lag searched while learning the lags (:meth:`learn_lags`), in samples.

    Attributes
    ----------
    a_ : ndarray, shape (na + 1,)
        Denominator coefficients, ``a_[0] = 1``.
    b_ : ndarray, shape (m, nb + 1)
        Numerator coefficients per input.
    lag_range_ : tuple of int
        Delay-aware operators only: the lags seen on their own training runs; later runs are searched there.
    """

    def __init__(self, output: str, inputs: Sequence[str], na: int = 6, nb: int = 6, lag_input: str | None = None,
                 max_lag: int = 40):
        self.output, self.inputs, self.na, self.nb = output, tuple(inputs), int(na), int(nb)
        self.lag_input, self.max_lag = lag_input, int(max_lag)

    @property
    def length(self) -> int:
        """Samples of past one equation reads, max(na, nb) + 1."""
        return max(self.na, self.nb) + 1

    @property
    def parameter_count(self) -> int:
        """Fitted coefficients: na poles and nb + 1 per input."""
        return self.na + (self.nb + 1) * len(self.inputs)

    def _channels(self, run: Run, lag: int = 0) -> np.ndarray:
        """The inputs (m, N), ``lag_input`` delayed by ``lag`` samples."""
        return np.stack([shift(signal(run, name), lag) if name == self.lag_input else signal(run, name)
                         for name in self.inputs])

    @serial
    def fit(self, runs: Sequence[Run]) -> RationalTransmissibility:
        """Identify A and the B_m on runs at lag 0 (equation-error least squares, accumulated run by run)."""
        check_runs(runs, need=self.length + 1)
        self.__dict__.pop("lag_range_", None)
        p, size = self.length - 1, self.na + len(self.inputs) * (self.nb + 1)
        normal, moment = np.zeros((size, size)), np.zeros(size)
        for run in runs:
            z, u = signal(run, self.output), self._channels(run)
            past = np.lib.stride_tricks.sliding_window_view(z, self.na + 1)[p - self.na:, :-1][:, ::-1]
            inputs = [np.lib.stride_tricks.sliding_window_view(x, self.nb + 1)[p - self.nb:, ::-1] for x in u]
            rows = np.concatenate([-past, *inputs], axis=1)
            normal += rows.T @ rows
            moment += rows.T @ z[p:]
        theta = np.linalg.lstsq(normal, moment, rcond=None)[0]
        self.a_ = np.concatenate([[1.0], theta[: self.na]])
        self.b_ = theta[self.na:].reshape(len(self.inputs), self.nb + 1)
        if self.na and np.max(np.abs(np.roots(self.a_))) >= 1.0:
            raise UnstableFitError(f"the rational operator {self.output} from {', '.join(self.inputs)} identified "
                                   f"an unstable denominator (na={self.na}); choose a lower order")
        return self

    def estimate(self, run: Run, lag: int = 0) -> np.ndarray:
        """The simulated output, ``lag_input`` delayed by ``lag`` samples, shape (N,)."""
        from scipy.signal import lfilter

        return sum(lfilter(b, self.a_, x) for b, x in zip(self.b_, self._channels(run, lag)))

    @property
    def realigns_estimate(self) -> bool:
        """A delay-aware operator whose lag input is its only input: delaying that input by a lag delays the
        estimate by the same lag (the operator is linear and time-invariant, from rest), so a causal imitator can
        learn the estimate at lag 0 and search the lag on its own past estimates."""
        return self.lag_input is not None and self.inputs == (self.lag_input,)

    def _best_lag(self, run: Run, low: int, high: int) -> int:
        """The lag in low..high whose residual (over the samples every candidate shares) is smallest."""
        z = signal(run, self.output)[high:]
        errors = [np.mean((z - self.estimate(run, lag)[high:]) ** 2) for lag in range(low, high + 1)]
        return low + int(np.argmin(errors))

    def learn_lags(self, runs: Sequence[Run]) -> None:
        """A delay-aware operator's lag range: the lags (0..max_lag) that best realign each of ``runs``."""
        lags = [self._best_lag(run, 0, self.max_lag) for run in runs]
        self.lag_range_ = (min(lags), max(lags))

    def _check(self, run: Run) -> None:
        if not hasattr(self, "a_"):
            raise QbotLabError("the operator is not fitted")
        check_runs([run], need=self.length + 1)

    def predict(self, run: Run) -> tuple[np.ndarray, slice]:
        """The simulated output and its valid range (the whole run)."""
        self._check(run)
        lag = 0
        if self.lag_input is not None:
            lag = self._best_lag(run, *searched_lags(self))
        return self.estimate(run, lag), slice(0, run.samples)

    def windowed_norm(self, run: Run, window: int) -> np.ndarray:
        """The residual norm E(k, w) of (5.20) per sample; a delay-aware operator takes, in each window, the lag
        of its range that explains that window best (a delay that starts mid-run is realigned where it acts)."""
        self._check(run)
        z = signal(run, self.output)
        if self.lag_input is None:
            return windowed_norm(z - self.estimate(run, 0), window)
        low, high = searched_lags(self)
        return np.min([windowed_norm(z - self.estimate(run, lag), window) for lag in range(low, high + 1)], axis=0)

    def to_json(self) -> dict:
        """Settings and coefficients as JSON values."""
        out = {"kind": "rational", "output": self.output, "inputs": list(self.inputs), "na": self.na,
               "nb": self.nb, "lag_input": self.lag_input, "max_lag": self.max_lag}
        if hasattr(self, "a_"):
            out.update(a=self.a_.tolist(), b=self.b_.tolist())
        if hasattr(self, "lag_range_"):
            out["lag_range"] = list(self.lag_range_)
        return out

    @classmethod
    def from_json(cls, data: dict) -> RationalTransmissibility:
        """The inverse of :meth:`to_json`."""
        op = cls(data["output"], data["inputs"], na=int(data["na"]), nb=int(data["nb"]),
                 lag_input=data["lag_input"], max_lag=int(data["max_lag"]))
        if "a" in data:
            op.a_ = np.asarray(data["a"], dtype=float).reshape(op.na + 1)
            op.b_ = np.asarray(data["b"], dtype=float).reshape(len(op.inputs), op.nb + 1)
        if "lag_range" in data:
            op.lag_range_ = tuple(int(x) for x in data["lag_range"])
        return op
