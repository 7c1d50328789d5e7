"""The simulators runs and datasets come from: ``qbot`` (the MuJoCo QBot 2e testbed) and ``cav`` (the paper's
linear five-vehicle platoon). Both write the same :class:`~qbot_lab.runs.Run` records, so datasets, experts and
novices serve either; a configuration's type says which platform it belongs to."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from .errors import ConfigError

__all__ = ["PLATFORMS", "platform_of", "config_from_mapping", "simulator", "fault_classes"]

PLATFORMS = ("qbot", "cav")


def platform_of(config: Any) -> str:
    """``"cav"`` for a :class:`~qbot_lab.cav.config.CAVConfig`, else ``"qbot"``."""
    from .cav.config import CAVConfig

    return "cav" if isinstance(config, CAVConfig) else "qbot"


def _check(platform: str) -> None:
    if platform not in PLATFORMS:
        raise ConfigError(f"unknown platform {platform!r}; known: {', '.join(PLATFORMS)}")


def config_from_mapping(values: Mapping[str, Any], platform: str = "qbot") -> Any:
    """The platform's configuration from JSON/TOML values (unknown keys refused)."""
    from .config import ExperimentConfig, from_mapping

    _check(platform)
    if platform == "cav":
        from .cav.config import CAVConfig

        return from_mapping(values, CAVConfig)
    return from_mapping(values, ExperimentConfig)


def simulator(platform: str, threads: int = 1) -> Callable[[Any, Sequence[int]], list]:
    """``simulate(config, seeds) -> runs`` of the platform (``threads``: the testbed's MuJoCo batch threads)."""
    _check(platform)
    if platform == "cav":
        from .cav.simulate import simulate

        return simulate
    from .experiment import simulate

    return lambda config, seeds: simulate(config, seeds, threads=threads)


def fault_classes(platform: str) -> tuple[str, ...]:
    """Fault class names the platform can simulate."""
    _check(platform)
    if platform == "cav":
        from .cav.config import CAV_FAULTS

        return CAV_FAULTS
    from .faults import fault_names

    return tuple(fault_names())
