"""Band-limited white noise: the one construction used for the reference and for every fault signal.

Construction (read as Simulink's *Band-Limited White Noise* block, then scaled to a stated maximum):

1. Draw one standard normal sample per hold period ``T``, enough to cover the run:
   ``n = max(1, ceil(duration / T))`` samples ``g_0 .. g_{n-1}``.
2. Scale so the largest absolute sample equals the stated maximum amplitude ``A``:
   ``s_j = A * g_j / max_j |g_j|``. No clipping is needed and none is done; ``max |s| = A`` exactly.
3. Zero-order hold: ``s(t) = s_j`` for ``j T <= t < (j + 1) T``; the run's last instant ``t = duration`` keeps
   the last sample. No smoothing.

With a fault frequency ``f`` the hold period is ``T = 1 / f`` (0.02 to 1 Hz gives 1 to 50 s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["HeldNoise", "band_limited_noise", "burst_states"]


@dataclass(frozen=True)
class HeldNoise:
    """A zero-order-held noise signal: ``values[j]`` holds on ``[j * period, (j + 1) * period)``."""

    values: np.ndarray
    period: float

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        """Signal value at times ``t`` in s (clamped to the last sample past the end)."""
        index = np.floor(np.asarray(t, dtype=float) / self.period + 1e-9).astype(np.int64)
        return self.values[np.clip(index, 0, len(self.values) - 1)]


def band_limited_noise(
    rng: np.random.Generator, *, duration: float, amplitude: float, period: float
) -> HeldNoise:
    """Band-limited white noise over ``[0, duration]`` s with ``max |signal| = amplitude``.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the Gaussian samples.
    duration : float
        Time span to cover, in s.
    amplitude : float
        Maximum absolute value of the signal (m/s for speeds).
    period : float
        Hold period in s (the inverse of the signal's frequency).
    """
    if not (duration >= 0 and period > 0 and amplitude >= 0):
        raise ValueError(f"need duration >= 0, period > 0, amplitude >= 0; got {duration}, {period}, {amplitude}")
    samples = rng.standard_normal(max(1, int(np.ceil(duration / period - 1e-9))))
    return HeldNoise(values=amplitude * samples / np.max(np.abs(samples)), period=float(period))


def burst_states(draws: np.ndarray, enter: float, leave: float) -> np.ndarray:
    """States of a two-state (Gilbert) Markov chain, one step per entry of ``draws`` along its last axis.

    ``draws`` are uniform in [0, 1). The chain starts good; after a good step it turns bad where the draw is below
    ``enter``, after a bad step it turns good where the draw is below ``leave`` (per-step probabilities). Returns
    a bool array of ``draws``' shape, True where the step is bad.
    """
    states = np.zeros(draws.shape, dtype=bool)
    state = np.zeros(draws.shape[:-1], dtype=bool)
    for k in range(draws.shape[-1]):
        u = draws[..., k]
        state = np.where(state, u >= leave, u < enter)
        states[..., k] = state
    return states
