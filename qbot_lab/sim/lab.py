"""The lab tier: how real QBot 2e robots depart from the design model, one ``[lab]`` key per departure.

Every key is off (0 or an empty range) by default, which is the design tier: the testbed as designed, with
today's bits. The packaged preset ``presets/lab.toml`` turns each on with a magnitude taken from a source; the
sources are tabled in ``assets/mjcf/qbot2e/README.md`` ("Lab tier"). The Wi-Fi departures live in
``[channel]`` and the wider manufacturing spreads in ``[tolerance]``, beside the keys they extend.

Each run draws its lab state (floor friction per wheel, caster friction, battery voltage, loop jitter, gyro
bias, scale and noise) from its own ``lab`` random stream, so turning the lab on changes no other draw.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from qbot_lab.config import check_non_negative, check_range
from qbot_lab.errors import ConfigError

__all__ = ["LabConfig", "LabState", "draw_lab", "gyro_reading", "scale_departures", "GYRO_RANGE"]

#: Full scale of the L3G4200D gyro as the Kobuki sets it, deg/s (kobuki anatomy.rst).
GYRO_RANGE = 250.0

#: What an empty range means in the design tier, as a point a departure starts from: the MJCF's tyre friction
#: (``qbot2e.xml``) and its supply, the actuators' control range. Other empty ranges start from 0.
DESIGN_POINTS = {("lab", "wheel_friction"): 1.0, ("lab", "battery"): 14.8}
#: Keys that are on or off rather than a magnitude: any positive scale takes the lab's value.
SWITCHES = {("lab", "sensor_period"), ("channel", "reference_link")}


def _check_optional_range(name: str, value: tuple[float, ...], strict: bool = False) -> None:
    if value:  # empty: the departure is off
        check_range(name, value, strict=strict)


@dataclass(frozen=True)
class LabConfig:
    """The robots' departures from the design model (all off by default: the design tier).

    Parameters
    ----------
    wheel_friction : tuple of float
        ``[low, high]`` sliding friction coefficient of each tyre on the floor, drawn per run and wheel; empty: the
        MJCF's 1.0 for every tyre. A wheel slips when its drive force exceeds it.
    caster_friction : tuple of float
        ``[low, high]`` sliding friction of each caster ball on the floor, drawn per run and caster; empty: the
        design's frictionless casters.
    drive_friction : float
        Coulomb friction torque of each wheel's gear train and motor, N m at the wheel.
    dead_zone : float
        Motor-driver dead band in V: a command of smaller magnitude gives the motor no voltage.
    backlash : float
        Gear backlash in rad at the wheel: on a torque reversal the motor (and its encoder) turns this far before
        the wheel does.
    battery : tuple of float
        ``[low, high]`` battery voltage at the start of a run in V, drawn per run; it is the PI loop's supply
        limit. Empty: the supply is the actuator's control range.
    discharge : float
        Fall of the battery's open-circuit voltage over the run in V/s.
    internal_resistance : float
        Battery internal resistance in ohm: the supply sags by this times the robot's motor current.
    loop_jitter : float
        Wake-up latency of the 100 Hz control loop in s, drawn uniformly in ``[0, loop_jitter]`` per tick and
        robot: the loop reads its encoders that much later than it believes.
    sensor_period : float
        Period in s at which the base reports its encoders to the loop (a whole number of controller periods);
        0: every tick.
    gyro_noise : float
        Rate noise density of the gyro in deg/s per sqrt(Hz), over the base's sensor bandwidth.
    gyro_bias : float
        Half-width in deg/s of the residual bias each robot's gyro keeps after its start-up calibration.
    gyro_scale : float
        Half-width of each gyro's relative scale error.
    gyro_resolution : float
        Gyro quantum in deg/s per digit; 0: unquantised.
    """

    wheel_friction: tuple[float, ...] = ()
    caster_friction: tuple[float, ...] = ()
    drive_friction: float = 0.0
    dead_zone: float = 0.0
    backlash: float = 0.0
    battery: tuple[float, ...] = ()
    discharge: float = 0.0
    internal_resistance: float = 0.0
    loop_jitter: float = 0.0
    sensor_period: float = 0.0
    gyro_noise: float = 0.0
    gyro_bias: float = 0.0
    gyro_scale: float = 0.0
    gyro_resolution: float = 0.0

    def __post_init__(self) -> None:
        _check_optional_range("lab.wheel_friction", self.wheel_friction, strict=True)
        _check_optional_range("lab.caster_friction", self.caster_friction)
        _check_optional_range("lab.battery", self.battery, strict=True)
        for f in fields(self):
            if f.type in ("float", float):
                check_non_negative(f"lab.{f.name}", getattr(self, f.name))
        if self.gyro_scale >= 0.5:
            raise ConfigError(f"lab.gyro_scale must be below 0.5 (a relative error), got {self.gyro_scale!r}")
        if self.battery and self.dead_zone >= self.battery[0]:
            raise ConfigError(f"lab.dead_zone ({self.dead_zone} V) must lie below the lowest battery voltage "
                              f"({self.battery[0]} V)")

    @property
    def enabled(self) -> bool:
        """Whether any departure is on (False: the design tier)."""
        return any(getattr(self, f.name) for f in fields(self))

    @property
    def gyro_enabled(self) -> bool:
        """Whether the gyro departs from an ideal rate sensor."""
        return bool(self.gyro_noise or self.gyro_bias or self.gyro_scale or self.gyro_resolution)


@dataclass(frozen=True)
class LabState:
    """One run's drawn lab state.

    Attributes
    ----------
    wheel_friction : ndarray, shape (robots, 2)
        Sliding friction of each tyre (left, right); NaN where the lab keeps the MJCF's.
    caster_friction : ndarray, shape (robots, 2)
        Sliding friction of each caster (front, back); NaN where the casters stay frictionless.
    battery : float
        Battery voltage at t = 0 in V (NaN: the actuator's control range).
    jitter : ndarray, shape (ticks, robots)
        Each controller tick's wake-up latency in s.
    gyro_bias : ndarray, shape (robots,)
        Gyro bias in rad/s.
    gyro_scale : ndarray, shape (robots,)
        Gyro relative scale error.
    gyro_noise : ndarray, shape (robots, samples)
        Gyro white noise at each logged sample in rad/s.
    """

    wheel_friction: np.ndarray
    caster_friction: np.ndarray
    battery: float
    jitter: np.ndarray
    gyro_bias: np.ndarray
    gyro_scale: np.ndarray
    gyro_noise: np.ndarray

    def params(self) -> dict:
        """What the run's metadata records of its lab state (``meta["lab"]``)."""
        def listed(a: np.ndarray) -> list:
            return np.where(np.isnan(a), None, a).tolist()
        return {"wheel_friction": listed(self.wheel_friction), "caster_friction": listed(self.caster_friction),
                "battery_v": None if np.isnan(self.battery) else float(self.battery),
                "gyro_bias_deg_s": np.degrees(self.gyro_bias).tolist(), "gyro_scale": self.gyro_scale.tolist(),
                "loop_jitter_max_s": float(self.jitter.max(initial=0.0))}


def draw_lab(rng: np.random.Generator, lab: LabConfig, robots: int, ticks: int, samples: int,
             sensor_rate: float) -> LabState:
    """Draw one run's lab state from its ``lab`` stream.

    The same unit draws are taken whatever the magnitudes, so scaling a departure keeps every other draw, and
    the gyro's white noise has standard deviation ``gyro_noise * sqrt(sensor_rate / 2)`` (its density over the
    Nyquist band of the base's ``sensor_rate`` in Hz).
    """
    unit = rng.random((robots, 4))
    jitter = lab.loop_jitter * rng.random((ticks, robots))
    gyro = rng.uniform(-1.0, 1.0, (robots, 2))
    noise = rng.standard_normal((robots, samples))
    battery = rng.random()

    def spread(bounds: tuple[float, ...], u: np.ndarray) -> np.ndarray:
        return bounds[0] + (bounds[1] - bounds[0]) * u if bounds else np.full(u.shape, np.nan)

    sigma = np.radians(lab.gyro_noise) * np.sqrt(0.5 * sensor_rate)
    return LabState(
        wheel_friction=spread(lab.wheel_friction, unit[:, :2]),
        caster_friction=spread(lab.caster_friction, unit[:, 2:]),
        battery=float(spread(lab.battery, np.array(battery))),
        jitter=jitter,
        gyro_bias=np.radians(lab.gyro_bias) * gyro[:, 0],
        gyro_scale=lab.gyro_scale * gyro[:, 1],
        gyro_noise=sigma * noise,
    )


def gyro_reading(true_rate: np.ndarray, bias: np.ndarray, scale: np.ndarray, noise: np.ndarray,
                 resolution: float) -> np.ndarray:
    """Gyro yaw rates in rad/s from true ones (any shape ending in robots): scale error, bias and noise, then
    quantised to ``resolution`` (deg/s per digit; 0: not) and saturated at :data:`GYRO_RANGE`."""
    rate = (1.0 + scale) * true_rate + bias + noise
    if resolution > 0:
        quantum = np.radians(resolution)
        rate = np.round(rate / quantum) * quantum
    limit = np.radians(GYRO_RANGE)
    return np.clip(rate, -limit, limit)


def scale_departures(design: dict, lab: dict, scale: float) -> dict:
    """The tables of ``lab`` (a preset's, e.g. ``presets/lab.toml``) moved ``scale`` of the way from ``design``
    (a configuration mapping): each number ``d + scale * (l - d)``, each range element-wise from the design's
    point, each switch on for any positive scale. 0 gives the design's values, 1 the lab's, 2 twice the lab's
    departures; the configuration refuses a result outside its physical range."""
    if not scale > 0:
        return {}
    if scale == 1:
        return lab
    moved: dict[str, dict] = {}
    for section, table in lab.items():
        for key, value in table.items():
            start = design.get(section, {}).get(key)
            if (section, key) in SWITCHES or isinstance(value, bool):
                new = value
            elif isinstance(value, list):
                point = DESIGN_POINTS.get((section, key), 0.0)
                origin = start if start else [point] * len(value)
                new = [o + scale * (v - o) for o, v in zip(origin, value)]
            else:
                new = start + scale * (value - start)
            moved.setdefault(section, {})[key] = new
    return moved
