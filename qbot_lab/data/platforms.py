"""The simulators runs and datasets come from, each a :class:`Platform` registered once by name: ``qbot`` (the
MuJoCo QBot 2e testbed) and ``cav`` (the paper's linear five-vehicle platoon). Both write the same
:class:`~qbot_lab.runs.Run` records, so datasets, experts and novices serve either; a configuration's type says
which platform it belongs to, and a run's metadata names its platform (``qbot`` where it names none)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

from qbot_lab.errors import ConfigError

__all__ = ["Platform", "PLATFORMS", "get_platform", "platform_of", "platform_of_run", "config_from_mapping",
           "simulator", "fault_classes"]


@dataclass(frozen=True)
class Platform:
    """One simulator and what the classifiers need to know of it.

    Attributes
    ----------
    name : str
        The registry name (``qbot``, ``cav``); runs of other platforms than ``qbot`` record it in their metadata.
    config_class : type
        Its configuration (a frozen dataclass tree read with :func:`qbot_lab.config.from_mapping`).
    run : callable
        ``run(config, seeds, threads) -> list[Run]``: one run per seed.
    faults : callable
        ``faults() -> tuple[str, ...]``: the fault classes it can simulate.
    member : str
        How its members are named: member k (1-based) is ``f"{member}{k}"`` (``qbot2``, ``vehicle2``).
    order_grid : tuple of (int, int)
        The (d, r) FIR orders its experts try (noncausal, causal, in samples).
    yaw : bool
        Whether its runs have a yaw-rate channel (the CAV platoon drives straight).

    holding : callable
        ``holding() -> tuple[str, ...]``: the classes whose faults hold V2V messages back in time (an expert gives
        them a lag-aware operator).
    dropping : callable
        ``dropping() -> tuple[str, ...]``: the classes whose faults lose V2V messages (an expert gives them an
        operator on the speeds the receivers hold).
    switching : callable
        ``switching(config, sequence, segment) -> config``: a run of ``segment`` s of each class in ``sequence``.
    rational_orders : tuple of int
        Where not empty, the extended expert's hypotheses use rational operators (noise-free runs, where the
        equation-error fit is unbiased) and validation picks their order from these
        (:mod:`qbot_lab.diagnosis.operators.rational`); empty: FIRs of ``order_grid``.
    healthy_relation : tuple of str
        The classes whose faults change no dynamics, so that their hypotheses use the healthy relation (with
        ``rational_orders`` only: on FIRs, which cannot hold vehicle 5's healthy relation, it measured worse).
    check : callable
        ``check(config)``: raise :class:`~qbot_lab.errors.ConfigError` where the configuration does not fit the
        simulator's model (what the configuration alone cannot know), before any work starts.
    """

    name: str
    config_class: type
    run: Callable[[Any, Sequence[int], int], list]
    faults: Callable[[], tuple[str, ...]]
    member: str
    order_grid: tuple[tuple[int, int], ...]
    yaw: bool
    holding: Callable[[], tuple[str, ...]]
    dropping: Callable[[], tuple[str, ...]]
    switching: Callable[[Any, Sequence[str], float], Any]
    rational_orders: tuple[int, ...] = ()
    healthy_relation: tuple[str, ...] = ()
    check: Callable[[Any], None] = lambda config: None

    def member_name(self, index: int) -> str:
        """Name of member ``index`` (1-based)."""
        return f"{self.member}{index}"


def _qbot() -> Platform:
    from qbot_lab.sim.config import ExperimentConfig
    from qbot_lab.sim.experiment import simulate
    from qbot_lab.sim.faults import fault_names, get_fault
    from qbot_lab.sim.testbed import Testbed

    def switching(config, sequence, segment):
        return config.replace(sim={"duration": segment * len(sequence)},
                              fault={"name": "switching",
                                     "switching": {"sequence": list(sequence), "segment": segment}})

    return Platform(
        name="qbot", config_class=ExperimentConfig,
        run=lambda config, seeds, threads: simulate(config, seeds, threads=threads),
        faults=fault_names, member="qbot",
        order_grid=tuple((d, r) for d in (0, 2, 5, 10, 20) for r in (5, 10, 20)), yaw=True,
        holding=lambda: tuple(name for name in fault_names() if get_fault(name).holds_messages),
        dropping=lambda: tuple(name for name in fault_names() if get_fault(name).drops_messages),
        switching=switching, check=Testbed)  # building the testbed checks the configuration against its model


def _cav() -> Platform:
    from qbot_lab.cav.config import CAVConfig
    from qbot_lab.cav.faults import fault_names, get_fault
    from qbot_lab.cav.simulate import simulate

    def switching(config, sequence, segment):
        return config.replace(sim={"duration": segment * len(sequence)},
                              fault={"name": "switching", "switching_sequence": list(sequence),
                                     "switching_segment": segment})

    # the vehicles have modes of 4-17 s (models 2 and 3): the paper's operator and the detectors try causal parts
    # of 5-20 s; the extended expert's hypotheses are rational (poles hold the 17 s mode that a 20 s FIR cannot),
    # and FDI and delay, which change no car's dynamics, use the healthy relation
    return Platform(
        name="cav", config_class=CAVConfig, run=lambda config, seeds, threads: simulate(config, seeds),
        faults=fault_names, member="vehicle",
        order_grid=tuple((d, r) for d in (0, 5) for r in (50, 100, 150, 200)), yaw=False,
        holding=lambda: tuple(name for name in fault_names() if get_fault(name).holds_messages),
        dropping=lambda: (), switching=switching, rational_orders=(2, 4, 6, 8),
        healthy_relation=("fdi", "delay"))


#: The registered platforms: name -> a maker, called once on first use (so no simulator is imported before).
PLATFORMS: dict[str, Callable[[], Platform]] = {"qbot": _qbot, "cav": _cav}


@cache
def get_platform(name: str) -> Platform:
    """The platform registered as ``name``."""
    try:
        make = PLATFORMS[name]
    except KeyError:
        raise ConfigError(f"unknown platform {name!r}; known: {', '.join(PLATFORMS)}") from None
    return make()


def platform_of(config: Any) -> str:
    """The name of the platform whose configuration ``config`` is."""
    for name in PLATFORMS:
        if isinstance(config, get_platform(name).config_class):
            return name
    raise ConfigError(f"{type(config).__name__} is the configuration of no registered platform")


def platform_of_run(run: Any) -> Platform:
    """The platform a :class:`~qbot_lab.runs.Run` came from (its metadata's ``platform``, else ``qbot``)."""
    return get_platform(run.meta.get("platform", "qbot"))


def config_from_mapping(values: Mapping[str, Any], platform: str = "qbot") -> Any:
    """The platform's configuration from JSON/TOML values (unknown keys refused)."""
    from qbot_lab.config import from_mapping

    return from_mapping(values, get_platform(platform).config_class)


def simulator(platform: str, threads: int = 1) -> Callable[[Any, Sequence[int]], list]:
    """``simulate(config, seeds) -> runs`` of the platform (``threads``: the testbed's MuJoCo batch threads)."""
    run = get_platform(platform).run
    return lambda config, seeds: run(config, seeds, threads)


def fault_classes(platform: str) -> tuple[str, ...]:
    """Fault class names the platform can simulate."""
    return tuple(get_platform(platform).faults())
