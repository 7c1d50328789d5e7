"""Each robot's forward depth sensor, the QBot 2e's Kinect, as MuJoCo ``rangefinder`` rays, and the follower law
that keeps the gap from it.

The Kinect (v1) sees a 57 deg wide depth image at up to 30 frames/s; its depth is the distance along the optical
axis. A platoon follower needs one number from it: the depth of the nearest thing ahead. The model keeps the
image's row at the height of the predecessor's base: ``RAYS`` rangefinder sites in a horizontal fan of
``FAN`` degrees at the front of the base, 0.07 m above the floor, and the reading is the smallest of their depths
(distance times the cosine of the ray's angle). Off by default (the design tier's scene has no rays).

Depth noise and limits (Khoshelham and Elberink, "Accuracy and resolution of Kinect depth data for indoor mapping
applications", Sensors 12(2):1437-1454, 2012): the random error grows with the square of the depth, from a few mm
at 0.5 m to about 4 cm at the sensor's 5 m maximum, so sigma = 1.6e-3 m^-1 x depth^2; readings nearer than
0.5 m or farther than 5 m are missing. MuJoCo casts the rays once per frame (the sensors' ``interval``, 30 frames/s)
and holds them in between, so the 10 Hz follower reads the newest frame, up to 33 ms old, and the rays cost a sixth of
what they would at every physics step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qbot_lab.config import check_bool, check_non_negative, check_positive
from qbot_lab.errors import ConfigError

__all__ = ["RangeConfig", "RAYS", "FAN", "add_rangefinders", "depth_reading", "RangeFollower"]

#: Rays in the fan and its full width in degrees: at the 3 m platoon gap neighbouring rays lie 0.2 m apart, less
#: than a base's 0.35 m, so a predecessor within +-12 deg of the heading is always seen.
RAYS = 7
FAN = 24.0
#: Where the rays start in the base's frame, m: just ahead of its 0.176 m radius, at the base's mid-height.
ORIGIN = (0.18, 0.0, 0.06)


@dataclass(frozen=True)
class RangeConfig:
    """``[range]``: the followers' depth sensor and the law that follows from it.

    Parameters
    ----------
    enabled : bool
        Add the rays to every robot and record each robot's depth reading (m; NaN where none) in its run.
    noise : float
        Depth noise coefficient in 1/m: sigma = noise x depth^2 (Khoshelham and Elberink 2012: 4 cm at 5 m).
    min_depth, max_depth : float
        The sensor's range in m; outside it the reading is missing.
    gap_gain : float
        Spacing feedback of the range law in 1/s: desired speed = predecessor's estimated speed + gap_gain x
        (depth - target depth).
    rate_time_constant : float
        Time constant in s of the first-order filter on the range rate (the predecessor's speed relative to the
        follower), which the depth noise would otherwise make useless at 10 Hz.
    speed_limit : float
        Largest desired speed magnitude the range law asks for, m/s (the Kobuki's 0.7 m/s).
    frame_rate : float
        Depth frames per s (the Kinect's 30); the rays are cast once per frame.
    """

    enabled: bool = False
    noise: float = 1.6e-3
    min_depth: float = 0.5
    max_depth: float = 5.0
    gap_gain: float = 0.4
    rate_time_constant: float = 0.5
    speed_limit: float = 0.7
    frame_rate: float = 30.0

    def __post_init__(self) -> None:
        check_bool("range.enabled", self.enabled)
        for name in ("noise", "min_depth", "gap_gain"):
            check_non_negative(f"range.{name}", getattr(self, name))
        for name in ("max_depth", "rate_time_constant", "speed_limit", "frame_rate"):
            check_positive(f"range.{name}", getattr(self, name))
        if self.min_depth >= self.max_depth:
            raise ConfigError(f"range.min_depth ({self.min_depth} m) must lie below range.max_depth "
                              f"({self.max_depth} m)")


def _ray_angles() -> np.ndarray:
    return np.radians(np.linspace(-FAN / 2, FAN / 2, RAYS))


_COSINES = np.cos(_ray_angles())  # a ray's distance to depth


def add_rangefinders(spec, frame_rate: float) -> None:
    """Add the fan of rangefinder sites and sensors (``range0`` ..) to one robot's spec (its body ``base``), cast
    ``frame_rate`` times a s."""
    import mujoco

    base = spec.body("base")
    to_forward = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])  # a site's z axis onto the base's x
    for i, angle in enumerate(_ray_angles()):
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)]), to_forward)
        base.add_site(name=f"range{i}", pos=list(ORIGIN), quat=quat, size=[0.005, 0, 0], group=4)
        sensor = spec.add_sensor(type=mujoco.mjtSensor.mjSENS_RANGEFINDER, objtype=mujoco.mjtObj.mjOBJ_SITE,
                                 objname=f"range{i}", name=f"range{i}", intprm=[1, 0, 0])  # 1: distance only
        sensor.nsample, sensor.interval = 1, [1.0 / frame_rate, 0.0]  # one frame kept, computed once per frame


def depth_reading(distances: np.ndarray, rng_normals: np.ndarray, config: RangeConfig) -> np.ndarray:
    """The sensor's reading in m from the rays' distances (..., RAYS; -1 where a ray hit nothing) and standard
    normal draws (...): the nearest depth plus its noise; NaN where nothing lies within the sensor's range."""
    depth = np.where(distances >= 0, distances * _COSINES, np.inf).min(axis=-1)
    depth = np.where((depth >= config.min_depth) & (depth <= config.max_depth), depth, np.nan)
    return depth + config.noise * depth**2 * rng_normals


class RangeFollower:
    """The range law of ``runs`` x ``robots`` followers: each holds its gap from its own depth reading.

    The predecessor's speed is estimated as the follower's measured speed plus the filtered range rate; the
    desired speed adds ``gap_gain`` x (depth - target), where the target is the depth at the start times a gap
    scale (1: the platoon's gap). Without a reading (nothing in range), the estimate and command are NaN: the
    caller falls back to the V2V message.
    """

    def __init__(self, config: RangeConfig, sample_time: float, target: np.ndarray):
        self.config, self.dt = config, sample_time
        self.target = np.asarray(target, dtype=float)  # (runs, robots), m
        self.rate = np.zeros_like(self.target)
        self.last = np.array(self.target)
        self._alpha = sample_time / (config.rate_time_constant + sample_time)

    def command(self, depth: np.ndarray, v: np.ndarray, gap_scale: np.ndarray) -> np.ndarray:
        """Desired speeds (runs, robots) in m/s from this sample's readings and measured speeds (m, m/s) and the
        gap scales in force (runs,); call once per sample."""
        seen = np.isfinite(depth) & np.isfinite(self.last)
        rate = np.where(seen, (depth - self.last) / self.dt, 0.0)
        self.rate = np.where(seen, self.rate + self._alpha * (rate - self.rate), self.rate)
        self.last = depth
        desired = v + self.rate + self.config.gap_gain * (depth - self.target * gap_scale[:, None])
        return np.clip(desired, -self.config.speed_limit, self.config.speed_limit)
