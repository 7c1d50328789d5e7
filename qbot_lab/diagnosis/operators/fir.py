"""Transmissibility operators identified as noncausal FIR models (paper Section 5.1, (5.21)-(5.25)).

A transmissibility operator relates measured outputs to other measured outputs, with no knowledge of the
inputs or the fault signal:

    z(k) = sum_{j=-d}^{r} H_j y(k - j)                                                    (5.21)

``z`` is one measured signal (the pseudo output), ``y`` stacks ``m`` others (the pseudo inputs); ``d`` taps look
into the future (noncausal part), ``r`` into the past. Signals are named ``"v1"``, ``"w2"``, ...: forward speed
(m/s) or yaw rate (rad/s) of robot 1, 2, ... as recorded in a :class:`~qbot_lab.runs.Run`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from qbot_lab.blas import serial
from qbot_lab.data.metrics import best_lag
from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run

__all__ = ["signal", "check_runs", "shift", "searched_lags", "FIRTransmissibility", "windowed_norm", "operator_to_json",
           "operator_from_json"]


def signal(run: Run, name: str) -> np.ndarray:
    """The signal ``name`` of a run: ``"v<i>"`` forward speed, ``"w<i>"`` yaw rate from the wheel encoders, or
    ``"g<i>"`` yaw rate from the gyro, of robot ``i`` (1-based); ``"h<i>"``, robot ``i - 1``'s speed as robot
    ``i`` holds it from its messages, beyond the link's usual age (:mod:`qbot_lab.diagnosis.operators.holds`)."""
    kind, index = name[0], int(name[1:]) - 1
    if kind == "h":
        if not 1 <= index < run.robots:
            raise QbotLabError(f"unknown signal {name!r}: a follower of a run of {run.robots} robots holds it")
        from qbot_lab.diagnosis.operators.holds import held_speed

        return held_speed(run.v[index - 1], run.msg_seq[index - 1])
    if kind == "g" and run.gyro is None:
        raise QbotLabError(f"signal {name!r} needs a gyro channel, which this run lacks (made before the testbed "
                           "recorded one); make the runs again")
    source = {"v": run.v, "w": run.yaw_rate, "g": run.gyro}.get(kind)
    if source is None or not 0 <= index < run.robots:
        raise QbotLabError(f"unknown signal {name!r} for a run of {run.robots} robots")
    return source[index]


def check_runs(runs: Sequence[Run], need: int = 1) -> int:
    """Check runs are usable together; returns their common length. Raises a clear error otherwise."""
    if len(runs) == 0:
        raise QbotLabError("no runs given")
    lengths = {run.samples for run in runs}
    if len(lengths) != 1:
        raise QbotLabError(f"runs have different lengths {sorted(lengths)}; use runs of one length")
    for run in runs:
        if not (np.all(np.isfinite(run.v)) and np.all(np.isfinite(run.yaw_rate))):
            raise QbotLabError(f"run with seed {run.meta.get('seed')} holds NaN or infinite samples")
    samples = lengths.pop()
    if samples < need:
        raise QbotLabError(f"runs have {samples} samples, fewer than the {need} the FIR order needs")
    return samples


def searched_lags(operator) -> tuple[int, int]:
    """(low, high) in samples: the lags a delay-aware operator searches, those its training runs showed, or
    0..max_lag before it has learnt them."""
    return getattr(operator, "lag_range_", (0, operator.max_lag))


def shift(x: np.ndarray, lag: int) -> np.ndarray:
    """``x`` delayed by ``lag`` samples, the start padded with the first value."""
    if lag == 0:
        return x
    return np.concatenate([np.full(lag, x[0]), x[:-lag]])


class FIRTransmissibility:
    """A noncausal FIR transmissibility operator, fitted by (ridge-regularised) least squares.

    Parameters
    ----------
    output : str
        The pseudo output, e.g. ``"v2"``.
    inputs : sequence of str
        The pseudo inputs, e.g. ``("v1", "v3")`` (paper: qbot2's speed from qbot1's and qbot3's).
    d : int
        Noncausal order: taps on ``y(k + 1) .. y(k + d)``.
    r : int
        Causal order: taps on ``y(k - 1) .. y(k - r)``.
    ridge : float
        Ridge penalty, relative to the mean diagonal of the normal matrix (0: plain least squares (5.22)).
    lag_input : str, optional
        Delay-aware operator: this input is first re-aligned by the lag, estimated from the data of each run
        (up to ``max_lag`` samples), by which ``lag_reference`` trails it; so one operator serves delays that
        differ from run to run.
    lag_reference : str, optional
        The signal whose lag behind ``lag_input`` is estimated (default: the output).
    max_lag : int
        Longest lag searched, in samples.

    Attributes
    ----------
    taps_ : ndarray, shape (d + r + 1, m)
        ``taps_[d + j]`` is ``H_j`` (j = -d .. r), which multiplies ``y(k - j)``: row 0 multiplies ``y(k + d)``.
    n_samples_ : int
        Equations the fit used.
    lag_range_ : tuple of int
        Delay-aware operators only: the lags (samples) seen in training; later runs are searched in this range,
        so the operator claims only delays like those it was identified on.
    """

    def __init__(self, output: str, inputs: Sequence[str], d: int = 10, r: int = 10, ridge: float = 0.0,
                 lag_input: str | None = None, lag_reference: str | None = None, max_lag: int = 40):
        self.output, self.inputs, self.d, self.r = output, tuple(inputs), d, r
        self.ridge, self.lag_input, self.max_lag = ridge, lag_input, max_lag
        self.lag_reference = lag_reference or output

    @property
    def length(self) -> int:
        """Number of taps per input, d + r + 1."""
        return self.d + self.r + 1

    @property
    def parameter_count(self) -> int:
        """Fitted taps, every input's (d + r + 1 each)."""
        return self.length * len(self.inputs)

    def _inputs(self, run: Run) -> tuple[np.ndarray, int]:
        """The stacked inputs (m, N), and the realigning lag in samples (0 unless delay-aware)."""
        channels = [signal(run, name) for name in self.inputs]
        lag = 0
        if self.lag_input is not None:
            low, high = searched_lags(self)
            lag = low + best_lag(signal(run, self.lag_input)[: run.samples - low],
                                     signal(run, self.lag_reference)[low:], high - low)
            channels = [shift(x, lag) if name == self.lag_input else x for x, name in zip(channels, self.inputs)]
        return np.stack(channels), lag

    def _design(self, run: Run) -> tuple[np.ndarray, slice]:
        """Rows phi(k) = (y(k + d) .. y(k - r)) for the valid k, and that range of k.

        k runs over r .. N-1-d, less the first ``lag`` samples of a realigned input (padding, not data).
        """
        y, lag = self._inputs(run)
        windows = np.lib.stride_tricks.sliding_window_view(y, self.length, axis=1)  # (m, N - L + 1, L)
        rows = windows[:, :, ::-1].transpose(1, 2, 0).reshape(windows.shape[1], -1)
        skip = min(lag, len(rows))
        return rows[skip:], slice(self.r + skip, run.samples - self.d)

    @serial
    def fit(self, runs: Sequence[Run]) -> FIRTransmissibility:
        """Identify the taps from runs (least squares over all their samples, (5.22)-(5.25)).

        The normal equations are accumulated run by run, so memory does not grow with the number of runs.
        """
        check_runs(runs, need=self.length + 1)
        self.__dict__.pop("lag_range_", None)
        size = self.length * len(self.inputs)
        normal, moment, count = np.zeros((size, size)), np.zeros(size), 0
        for run in runs:
            rows, valid = self._design(run)
            target = signal(run, self.output)[valid]
            normal += rows.T @ rows
            moment += rows.T @ target
            count += len(target)
        if self.ridge > 0:
            normal = normal + self.ridge * np.mean(np.diag(normal)) * np.eye(size)
        theta = np.linalg.lstsq(normal, moment, rcond=None)[0]
        self.taps_ = theta.reshape(self.length, len(self.inputs))
        self.n_samples_ = count
        if self.lag_input is not None:
            lags = [self._inputs(run)[1] for run in runs]
            self.lag_range_ = (min(lags), max(lags))
        return self

    @property
    def realigns_estimate(self) -> bool:
        """False: a lag-aware FIR realigns its input inside :meth:`predict`, by the lag its reference shows."""
        return False

    @serial
    def predict(self, run: Run) -> tuple[np.ndarray, slice]:
        """The estimate of the output (NaN outside the valid range) and the valid sample range."""
        if not hasattr(self, "taps_"):
            raise QbotLabError("the operator is not fitted")
        samples = check_runs([run], need=self.length + 1)
        estimate = np.full(samples, np.nan)
        rows, valid = self._design(run)
        estimate[valid] = rows @ self.taps_.reshape(-1)
        return estimate, valid

    def windowed_norm(self, run: Run, window: int) -> np.ndarray:
        """The residual norm E(k, w) of (5.20) per sample (NaN where the estimate or a full window is missing)."""
        return windowed_norm(signal(run, self.output) - self.predict(run)[0], window)


def operator_to_json(op: FIRTransmissibility) -> dict:
    """A fitted operator as JSON values (settings and taps)."""
    out = {"output": op.output, "inputs": list(op.inputs), "d": op.d, "r": op.r, "ridge": op.ridge,
           "lag_input": op.lag_input, "lag_reference": op.lag_reference, "max_lag": op.max_lag}
    if hasattr(op, "taps_"):
        out.update(taps=op.taps_.tolist(), n_samples=op.n_samples_)
    if hasattr(op, "lag_range_"):
        out["lag_range"] = list(op.lag_range_)
    return out


def operator_from_json(data: dict) -> FIRTransmissibility:
    """The inverse of :func:`operator_to_json`."""
    op = FIRTransmissibility(data["output"], data["inputs"], d=int(data["d"]), r=int(data["r"]),
                             ridge=float(data["ridge"]), lag_input=data["lag_input"],
                             lag_reference=data["lag_reference"], max_lag=int(data["max_lag"]))
    if "taps" in data:
        op.taps_ = np.asarray(data["taps"], dtype=float).reshape(op.length, len(op.inputs))
        op.n_samples_ = int(data["n_samples"])
    if "lag_range" in data:
        op.lag_range_ = tuple(int(x) for x in data["lag_range"])
    return op


def windowed_norm(residual: np.ndarray, window: int) -> np.ndarray:
    """E(k, w) = sqrt(sum_{i=k}^{k+w} e(i)^2) (5.20) over the finite part of ``residual``; NaN elsewhere.

    The last ``window`` samples of the finite part have no full window and are NaN.
    """
    out = np.full(residual.shape, np.nan)
    finite = np.flatnonzero(np.isfinite(residual))
    if finite.size <= window:
        return out
    start, stop = finite[0], finite[-1] + 1
    squares = np.concatenate([[0.0], np.cumsum(residual[start:stop] ** 2)])
    sums = squares[window + 1 :] - squares[: -window - 1]
    out[start : start + len(sums)] = np.sqrt(np.maximum(sums, 0.0))
    return out
