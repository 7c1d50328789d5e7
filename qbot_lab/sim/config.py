"""The testbed's validated, frozen configuration: the one place for every default number outside the MJCF.

Physical constants of the robot (masses, motor constants, geometry) live in the MJCF file
``assets/mjcf/qbot2e/qbot2e.xml``; everything else that a user may change lives here, except each fault class's
own settings, which live with the class in :mod:`qbot_lab.sim.faults` and appear here as ``[fault.<name>]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from qbot_lab.config import (
    check_bool,
    check_finite,
    check_non_negative,
    check_positive,
    from_mapping,
    is_multiple,
    merge,
    read_toml,
    to_mapping,
)
from qbot_lab.errors import ConfigError
from qbot_lab.sim.faults import FaultConfig, fault_settings
from qbot_lab.sim.lab import LabConfig
from qbot_lab.sim.rangefinder import RangeConfig

__all__ = ["SimConfig", "ReferenceConfig", "ControllerConfig", "PlatoonConfig", "FaultConfig", "ChannelConfig",
           "ToleranceConfig", "LabConfig", "RangeConfig", "ExperimentConfig", "MAX_ROBOTS", "experiment_config",
           "with_members", "load_config", "lab_tier", "fault_scaled"]

#: The most robots a platoon may have: the largest the testbed is built and tested for (QBot platoons of 3-10;
#: the highway platoons of 20-50 are the CAV model's).
MAX_ROBOTS = 10

#: The placement keys of a ``[fault.<name>]`` table and what ``"all"`` stands for in a platoon of n robots: every
#: follower (the leader's speed has no predecessor to be checked against), every V2V link.
_EVERYWHERE = {"robots": lambda n: list(range(2, n + 1)), "links": lambda n: list(range(1, n))}


@dataclass(frozen=True)
class SimConfig:
    """Time grid of a run.

    Parameters
    ----------
    duration : float
        Length of a run in s (paper: 50 s).
    sample_time : float
        Logging and V2V message period in s (paper: 0.1 s, so a 50 s run has 501 samples).
    timestep : float
        MuJoCo physics time step in s; the controller period must be a whole number of steps.
    """

    duration: float = 50.0
    sample_time: float = 0.1
    timestep: float = 0.005

    def __post_init__(self) -> None:
        check_positive("sim.duration", self.duration)
        check_positive("sim.sample_time", self.sample_time)
        check_positive("sim.timestep", self.timestep)
        if not is_multiple(self.duration, self.sample_time):
            raise ConfigError(
                f"sim.duration ({self.duration} s) must be a whole number of sample times ({self.sample_time} s)"
            )

    @property
    def samples(self) -> int:
        """Number of logged samples, both ends included (501 for 50 s at 0.1 s)."""
        return int(round(self.duration / self.sample_time)) + 1


@dataclass(frozen=True)
class ReferenceConfig:
    """qbot1's desired speed: band-limited white noise (see :mod:`qbot_lab.signals`).

    Parameters
    ----------
    amplitude : float
        Maximum absolute desired speed in m/s (paper: 0.15 m/s).
    period : float
        Hold period of the noise samples in s (not stated in the paper; assumed 0.5 s).
    """

    amplitude: float = 0.15
    period: float = 0.5

    def __post_init__(self) -> None:
        check_non_negative("reference.amplitude", self.amplitude)
        check_positive("reference.period", self.period)


@dataclass(frozen=True)
class ControllerConfig:
    """The QBot 2e's own wheel-speed loop (README of the robot model, "Controller").

    Parameters
    ----------
    rate : float
        Controller rate in Hz (the QUARC QBot 2e model runs at 100 Hz).
    kp : float
        Proportional gain in V per rad/s of wheel-speed error.
    ki : float
        Integral gain in V per rad of integrated wheel-speed error.
    """

    rate: float = 100.0
    kp: float = 0.157
    ki: float = 7.4

    def __post_init__(self) -> None:
        check_positive("controller.rate", self.rate)
        check_non_negative("controller.kp", self.kp)
        check_non_negative("controller.ki", self.ki)

    @property
    def period(self) -> float:
        """Controller period in s."""
        return 1.0 / self.rate


@dataclass(frozen=True)
class PlatoonConfig:
    """The robots and how they start.

    Parameters
    ----------
    robots : int
        Number of robots in the line (paper: 3; at most :data:`MAX_ROBOTS`); robot i + 1 follows robot i.
    spacing : float
        Initial distance between neighbouring robot centres in m (a robot is 0.35 m across).
    """

    robots: int = 3
    spacing: float = 3.0

    def __post_init__(self) -> None:
        if isinstance(self.robots, bool) or not isinstance(self.robots, int) or self.robots < 1:
            raise ConfigError(f"platoon.robots must be a positive whole number, got {self.robots!r}")
        if self.robots > MAX_ROBOTS:
            raise ConfigError(f"platoon.robots is {self.robots}, above the scene's limit of {MAX_ROBOTS} robots")
        check_positive("platoon.spacing", self.spacing)
        if self.spacing < 0.4:
            raise ConfigError(f"platoon.spacing must be at least 0.4 m so robots do not overlap, got {self.spacing!r}")


@dataclass(frozen=True)
class ChannelConfig:
    """The wireless channel's imperfections, all off by default (a message sent at t arrives at t).

    The V2V links always go through it; with ``reference_link`` the computer-to-qbot1 reference link does too.

    Parameters
    ----------
    latency : float
        Constant delivery latency in s.
    jitter : float
        Extra latency drawn uniformly in [0, jitter] s per message; above the 0.1 s message period, messages
        overtake each other and the receiver discards the late ones.
    jitter_tail : float
        Mean in s of a further, exponentially distributed latency per message (the heavy tail of Wi-Fi).
    loss : float
        Probability that a message is lost (in the channel's good state).
    duplication : float
        Probability that a message is delivered a second time, up to one message period later.
    burst_enter, burst_leave : float
        Per-message probabilities of entering and leaving the bad state of a Gilbert-Elliott chain (0: no bursts).
    burst_loss : float
        Probability that a message sent in the bad state is lost.
    burst_latency : float
        Extra latency in s of a message sent in the bad state (a latency spike).
    reference_link : bool
        Whether qbot1 receives its reference over the same kind of channel (else it has it at once).
    """

    latency: float = 0.0
    jitter: float = 0.0
    jitter_tail: float = 0.0
    loss: float = 0.0
    duplication: float = 0.0
    burst_enter: float = 0.0
    burst_leave: float = 1.0
    burst_loss: float = 0.0
    burst_latency: float = 0.0
    reference_link: bool = False

    def __post_init__(self) -> None:
        for name in ("latency", "jitter", "jitter_tail", "burst_latency"):
            check_non_negative(f"channel.{name}", getattr(self, name))
        for name in ("loss", "duplication"):
            value = getattr(self, name)
            check_finite(f"channel.{name}", value)
            if not 0.0 <= value < 1.0:
                raise ConfigError(f"channel.{name} must be a probability in [0, 1), got {value!r}")
        for name in ("burst_enter", "burst_leave", "burst_loss"):
            value = getattr(self, name)
            check_finite(f"channel.{name}", value)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"channel.{name} must be a probability in [0, 1], got {value!r}")
        if self.burst_enter > 0 and self.burst_leave == 0:
            raise ConfigError("channel.burst_leave must be above 0 when channel.burst_enter is (a burst must end)")
        check_bool("channel.reference_link", self.reference_link)


@dataclass(frozen=True)
class ToleranceConfig:
    """Manufacturing tolerances, drawn once per run and robot from the ``robot`` stream (uniform, relative).

    Parameters
    ----------
    mass : float
        Half-width of the relative spread of each robot's masses and inertias (0.05: within 5 %).
    wheel_radius : float
        Half-width of the relative spread of each robot's wheel radius (both wheels alike).
    motor_constant : float
        Half-width of the relative spread of each motor's constant K (per wheel).
    wheel_mismatch : float
        Half-width of the relative difference between a robot's right and left wheel radii (0: alike), which
        makes a robot that drives its wheels alike turn slowly.
    """

    mass: float = 0.05
    wheel_radius: float = 0.005
    motor_constant: float = 0.02
    wheel_mismatch: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mass", "wheel_radius", "motor_constant", "wheel_mismatch"):
            value = getattr(self, name)
            check_non_negative(f"tolerance.{name}", value)
            if value >= 0.5:
                raise ConfigError(f"tolerance.{name} must be below 0.5 (a relative spread), got {value!r}")


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that defines a run, apart from its seed."""

    sim: SimConfig = field(default_factory=SimConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    platoon: PlatoonConfig = field(default_factory=PlatoonConfig)
    fault: FaultConfig = field(default_factory=FaultConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    tolerance: ToleranceConfig = field(default_factory=ToleranceConfig)
    lab: LabConfig = field(default_factory=LabConfig)
    range: RangeConfig = field(default_factory=RangeConfig)

    def __post_init__(self) -> None:
        # the fault class checks what it needs of the other sections (robots, links, run length)
        self.fault.check(self, self.sim.duration)
        if not is_multiple(self.controller.period, self.sim.timestep):
            raise ConfigError(
                f"controller period ({self.controller.period} s) must be a whole number of "
                f"sim.timestep ({self.sim.timestep} s)"
            )
        if not is_multiple(self.sim.sample_time, self.controller.period):
            raise ConfigError(
                f"sim.sample_time ({self.sim.sample_time} s) must be a whole number of "
                f"controller periods ({self.controller.period} s)"
            )
        sensor = self.lab.sensor_period
        if sensor and not (is_multiple(sensor, self.controller.period) and is_multiple(self.sim.sample_time, sensor)):
            raise ConfigError(f"lab.sensor_period ({sensor} s) must be a whole number of controller periods "
                              f"({self.controller.period} s) and divide sim.sample_time ({self.sim.sample_time} s)")

    @property
    def substeps(self) -> int:
        """Physics steps per controller period."""
        return int(round(self.controller.period / self.sim.timestep))

    @property
    def ticks_per_sample(self) -> int:
        """Controller periods per logged sample."""
        return int(round(self.sim.sample_time / self.controller.period))

    def replace(self, **sections: Mapping[str, Any]) -> ExperimentConfig:
        """A copy with some values changed, e.g. ``cfg.replace(sim={"duration": 10.0})``."""
        return experiment_config(merge(to_mapping(self), sections))


def experiment_config(values: Mapping[str, Any]) -> ExperimentConfig:
    """An :class:`ExperimentConfig` from nested mappings (unknown keys and wrong types refused), where a fault
    table's ``robots = "all"`` stands for every follower (2..n) and ``links = "all"`` for every link (1..n-1) of
    the platoon's n robots."""
    platoon, fault = values.get("platoon", {}), values.get("fault")
    robots = platoon.get("robots", PlatoonConfig.robots) if isinstance(platoon, Mapping) else None
    if isinstance(fault, Mapping) and type(robots) is int:  # anything else: from_mapping names what is wrong
        def placed(table):
            return {key: _EVERYWHERE[key](robots) if key in _EVERYWHERE and value == "all" else value
                    for key, value in table.items()} if isinstance(table, Mapping) else table

        values = {**values, "fault": {name: placed(table) for name, table in fault.items()}}
    return from_mapping(values, ExperimentConfig)


def with_members(config: ExperimentConfig, robots: int) -> ExperimentConfig:
    """``config`` with a platoon of ``robots`` (2..:data:`MAX_ROBOTS`), every fault class placeable at every
    follower and link (``"all"``: one drawn per run)."""
    if isinstance(robots, bool) or not isinstance(robots, int) or not 2 <= robots <= MAX_ROBOTS:
        raise ConfigError(f"a platoon has 2 to {MAX_ROBOTS} members (the scene's limit), got {robots!r}")
    placements = {name: {f.name: "all" for f in fields(kind) if f.name in _EVERYWHERE}
                  for name, kind in fault_settings().items()}
    return config.replace(platoon={"robots": robots}, fault={k: v for k, v in placements.items() if v})


def load_config(path) -> ExperimentConfig:
    """Read an :class:`ExperimentConfig` from a TOML file (tables ``[sim]``, ``[reference]``, ...) or a packaged
    preset's name (``"design"``, ``"lab"``); keys it leaves out keep their defaults (the design tier)."""
    from qbot_lab.paths import config_path

    return experiment_config(read_toml(config_path(path)))


def lab_tier(config: ExperimentConfig, scale: float = 1.0) -> ExperimentConfig:
    """``config`` moved to the lab tier: the packaged ``lab`` preset's departures applied over it (its run
    length, reference and faults kept), each multiplied by ``scale`` (0: ``config`` itself; 1: the preset's;
    see :func:`qbot_lab.sim.lab.scale_departures`)."""
    from qbot_lab.paths import experiment_preset
    from qbot_lab.sim.lab import scale_departures

    check_non_negative("lab.scale", scale)
    if scale == 0:
        return config
    design = to_mapping(config)
    moved = scale_departures(design, read_toml(experiment_preset("lab")), scale)
    return experiment_config(merge(design, moved))


def fault_scaled(config: ExperimentConfig, scale: float) -> ExperimentConfig:
    """``config`` with the motor-noise and FDI amplitudes multiplied by ``scale`` (the delay class and the fault
    zoo's as they are): a weaker or stronger version of the paper's two amplitude faults."""
    check_non_negative("fault.scale", scale)
    fault = config.fault
    return config.replace(fault={"motor": {"amplitude": float(scale) * fault.motor.amplitude},
                                 "fdi": {"amplitude": float(scale) * fault.fdi.amplitude}})
