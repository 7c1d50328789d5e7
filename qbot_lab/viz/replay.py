"""Replaying a run file: the robots' poses at any frame rate, and what the run was doing at each frame.

A run records every robot's true planar pose (x, y, heading) at its sampling rate (0.1 s). A replay
interpolates those poses to the video's frame times (linearly; heading unwrapped first) and integrates each
wheel's angle from the recorded speeds, so the picture shows exactly where the simulation put every robot at each
sample. Re-simulating from the run's seed and configuration would give the same poses bit for bit (the testbed is
deterministic), at the cost of the simulation; the recorded poses need nothing but the file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run

__all__ = ["Replay", "fault_at", "platoon_model", "robot_colour", "LOOK_XML"]

#: The robots' look for pictures (massless visual geoms, never simulated), added to each robot's base.
LOOK_XML = "mjcf/qbot2e/look.xml"
#: Each robot's colour, in the pictures' colour bands and in the plots beside them (matplotlib's ``tab10``).
ROBOT_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                 "#bcbd22", "#17becf")


def robot_colour(index: int) -> str:
    """The colour of robot ``index`` (0-based) as ``#rrggbb``."""
    return ROBOT_COLOURS[index % len(ROBOT_COLOURS)]


@dataclass(frozen=True)
class Replay:
    """Frames of a run: ``times`` (F,) in s, ``poses`` (robots, F, 3) as x (m), y (m), heading (rad), and each
    robot's forward speed ``v`` (robots, F) in m/s."""

    run: Run
    times: np.ndarray
    poses: np.ndarray
    v: np.ndarray

    @classmethod
    def of(cls, run: Run, fps: float) -> Replay:
        """Frames of ``run`` at ``fps`` frames per second, from t = 0 to the run's end."""
        if not np.isfinite(fps) or fps <= 0:
            raise QbotLabError(f"frame rate must be a positive number, got {fps}")
        duration = float(run.t[-1] - run.t[0])
        times = run.t[0] + np.arange(int(np.floor(duration * fps + 1e-9)) + 1) / fps
        poses = np.empty((run.robots, len(times), 3))
        v = np.empty((run.robots, len(times)))
        for i in range(run.robots):
            heading = np.unwrap(run.pose[i, :, 2])
            for k, column in enumerate((run.pose[i, :, 0], run.pose[i, :, 1], heading)):
                poses[i, :, k] = np.interp(times, run.t, column)
            v[i] = np.interp(times, run.t, run.v[i])
        return cls(run, times, poses, v)

    @property
    def frames(self) -> int:
        return len(self.times)

    def wheel_angles(self, wheel_radius: float, track: float) -> np.ndarray:
        """Left and right wheel angles (rad), (robots, F, 2), integrated from the recorded speeds and yaw rates."""
        run = self.run
        half = 0.5 * track * run.yaw_rate
        surface = np.stack([run.v - half, run.v + half], axis=-1) / wheel_radius  # rad/s, (robots, N, 2)
        dt = np.diff(run.t, prepend=run.t[0])[None, :, None]
        angle = np.cumsum(surface * dt, axis=1)
        return np.stack([np.stack([np.interp(self.times, run.t, angle[i, :, w]) for w in (0, 1)], axis=-1)
                         for i in range(run.robots)])


def platoon_model(run: Run):
    """The composed platoon scene (``mujoco.MjModel``) with the run's robots at its recorded spacing, each dressed
    in the QBot 2e's look (:data:`LOOK_XML`) with its colour band; the simulated model is left as it is."""
    from qbot_lab.paths import asset_path
    from qbot_lab.sim.scene import ROOT_BODY, compose_platoon, load_spec

    def dress(spec, index: int) -> None:
        look = load_spec(asset_path(LOOK_XML))
        colour = robot_colour(index).lstrip("#")
        for part in ("band", "marker"):
            look.geom(part).rgba = [int(colour[k : k + 2], 16) / 255 for k in (0, 2, 4)] + [1.0]
        spec.body(ROOT_BODY).add_frame().attach_body(look.body("look"), "look_", "")

    spacing = float(run.meta.get("config", {}).get("platoon", {}).get("spacing", 3.0))
    return compose_platoon(run.robots, spacing, 0.005, edit=dress)


def fault_at(run: Run, t: float) -> tuple[str, str | None]:
    """The fault class and location acting at time ``t`` (s): the run's, or the current segment's."""
    fault = run.meta.get("fault", {})
    segments = fault.get("segments")
    if segments:
        current = next((s for s in segments if t < s["end"]), segments[-1])
        return current["name"], current.get("location")
    return run.label, fault.get("location")
