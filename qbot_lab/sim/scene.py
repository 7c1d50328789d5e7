"""Compose the platoon scene from the one robot file with MjSpec (prefixes qbot1/, qbot2/, ...)."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco

from qbot_lab.errors import AssetError
from qbot_lab.paths import ARENA_XML, ROBOT_XML, asset_path

__all__ = ["RobotGeometry", "robot_prefix", "load_spec", "compose_platoon", "robot_geometry", "file_digest"]

ROOT_BODY = "base"


def robot_prefix(index: int) -> str:
    """Name prefix of robot ``index`` (0-based): ``"qbot1/"`` for the leader."""
    return f"qbot{index + 1}/"


def load_spec(path: Path) -> mujoco.MjSpec:
    """Parse an MJCF file, turning MuJoCo's parse errors into one clear :class:`AssetError`."""
    path = Path(path)
    if not path.is_file():
        raise AssetError(f"missing MJCF file: {path}")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # MuJoCo raises ValueError with a multi-line message
        raise AssetError(f"cannot parse MJCF file {path}: {' '.join(str(exc).split())}") from None


def file_digest(path: Path) -> str:
    """SHA-256 of a file, recorded in run metadata so a run names the exact model it used."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def compose_platoon(
    robots: int, spacing: float, timestep: float, robot_xml: Path | None = None,
    edit: Callable[[mujoco.MjSpec, int], None] | None = None, userdata: int = 0,
) -> mujoco.MjModel:
    """The platoon scene: ``robots`` copies of the robot on the arena floor, in a line along +x.

    Parameters
    ----------
    robots : int
        Number of robots; ``qbot1`` leads at ``x = (robots - 1) * spacing``, the last one starts at ``x = 0``.
    spacing : float
        Distance between neighbouring robot centres in m.
    timestep : float
        Physics time step in s.
    robot_xml : Path, optional
        A robot MJCF to use instead of the packaged QBot 2e (same joint and actuator names).
    edit : callable, optional
        ``edit(spec, index)``, called with each robot's spec and its index (0-based) before it is attached (the
        lab tier's changes to the robot, the look of pictures).
    userdata : int
        Doubles of ``mjData.userdata`` per simulation (the compiled wheel loop's state).
    """
    robot_path = Path(robot_xml) if robot_xml is not None else asset_path(ROBOT_XML)
    world = load_spec(asset_path(ARENA_XML))
    first = load_spec(robot_path)
    # world.attach does not carry the robot's <option>: the parent sets it, from the robot file.
    world.option.integrator = first.option.integrator
    world.option.timestep = timestep
    world.nuserdata = userdata
    for index in range(robots):
        spec = first if index == 0 else load_spec(robot_path)  # a body can be attached from one spec only once
        if edit is not None:
            edit(spec, index)
        base = spec.body(ROOT_BODY)
        if base is None:
            raise AssetError(f"robot MJCF {robot_path} has no body named {ROOT_BODY!r}")
        frame = world.worldbody.add_frame(pos=[(robots - 1 - index) * spacing, 0.0, 0.0])
        frame.attach_body(base, robot_prefix(index), "")
    try:
        return world.compile()
    except Exception as exc:
        raise AssetError(f"cannot compile the platoon from {robot_path}: {' '.join(str(exc).split())}") from None


@dataclass(frozen=True)
class RobotGeometry:
    """Kinematic constants of a differential-drive robot, read from its model.

    Attributes
    ----------
    wheel_radius : float
        Wheel radius in m.
    track : float
        Distance between the wheel contact centres (wheel separation) in m.
    """

    wheel_radius: float
    track: float


def robot_geometry(model: mujoco.MjModel, prefix: str = "") -> RobotGeometry:
    """Wheel radius and track of the robot named with ``prefix`` in a compiled model."""
    try:
        left = model.body(f"{prefix}left_wheel")
        right = model.body(f"{prefix}right_wheel")
        radius = float(model.geom(f"{prefix}left_wheel").size[0])
    except KeyError as exc:
        raise AssetError(f"robot model lacks a wheel body or geom: {exc}") from None
    return RobotGeometry(wheel_radius=radius, track=float(abs(left.pos[1] - right.pos[1])))
