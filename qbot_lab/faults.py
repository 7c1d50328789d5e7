"""Fault classes, registered by name: a new class is a new registered object, not an ``if`` in the loop.

Only the healthy class exists until the wireless layer lands; the motor, FDI and delay faults register here.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

__all__ = ["Fault", "NoFault", "register", "fault_names", "get_fault"]

_REGISTRY: dict[str, type[Fault]] = {}


class Fault:
    """A fault class. ``draw`` picks one run's fault parameters; they go into the run's metadata."""

    name: ClassVar[str]

    def draw(self, rng: np.random.Generator) -> dict[str, Any]:
        """Draw this run's fault parameters (location, frequency, delay, amplitude) from ``rng``."""
        raise NotImplementedError


def register(cls: type[Fault]) -> type[Fault]:
    """Class decorator: make a fault class available by its ``name``."""
    if cls.name in _REGISTRY:
        raise ValueError(f"fault {cls.name!r} is registered already")
    _REGISTRY[cls.name] = cls
    return cls


def fault_names() -> tuple[str, ...]:
    """Names of the registered fault classes, in registration order."""
    return tuple(_REGISTRY)


def get_fault(name: str) -> Fault:
    """A fresh instance of the fault class ``name``."""
    try:
        return _REGISTRY[name]()
    except KeyError:
        raise KeyError(f"unknown fault {name!r}; known: {', '.join(_REGISTRY)}") from None


@register
class NoFault(Fault):
    """The healthy platoon."""

    name = "none"

    def draw(self, rng: np.random.Generator) -> dict[str, Any]:
        return {}
