"""One seed, split into named random streams: each stage draws from its own stream, never from global state."""

from __future__ import annotations

import numpy as np

__all__ = ["STREAMS", "streams", "check_seed"]

#: Stream names in spawn order. Append new names at the end only: reordering changes every run.
STREAMS = ("reference", "fault", "channel", "robot", "lab", "wifi", "range")


def check_seed(seed: object) -> int:
    """The seed as a non-negative int, or ValueError naming the bad value."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative whole number, got {seed!r}")
    return int(seed)


def streams(seed: int) -> dict[str, np.random.Generator]:
    """Independent generators named by :data:`STREAMS`, spawned from ``SeedSequence(seed)``."""
    children = np.random.SeedSequence(check_seed(seed)).spawn(len(STREAMS))
    return {name: np.random.Generator(np.random.PCG64(child)) for name, child in zip(STREAMS, children)}
