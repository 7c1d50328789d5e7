"""Offscreen video of a run: MuJoCo's renderer (EGL; software rendering where there is no GPU), a camera that
keeps every robot in view, an overlay with time, fault and speeds, H.264 through imageio-ffmpeg.

Tuned for CPU rendering: no shadows, reflections, skybox or multisampling, and coarser tessellation (each costs
more than it shows at 640 x 480 on llvmpipe). The package sets ``MUJOCO_GL=egl`` (unless the user chose another
backend) before MuJoCo is first imported.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run
from qbot_lab.viz.replay import Replay, fault_at, robot_colour

__all__ = ["CAMERAS", "RunRenderer", "PlotPanel", "write_video", "RenderError"]

#: Named views: (azimuth, elevation) in degrees; all track the robots and come as close as keeps them in view.
#: ``track`` looks down on the platoon laid along the frame's diagonal, the longest line a frame holds, so that
#: three robots 3 m apart each stand about 40 px tall at 640 x 480.
CAMERAS = {"track": (55.0, -72.0), "side": (90.0, -8.0), "top": (90.0, -89.0), "chase": (180.0, -20.0)}
_FOVY = 45.0  # degrees, MuJoCo's free-camera default
_RADIUS, _HEIGHT = 0.18, 0.28  # m: what of a robot must stay in the frame (the base's radius, the Kinect's top)
_MARGIN = 0.025  # of the frame's height, kept free around the robots
_FOLLOW_DISTANCE = 1.6  # m from a followed robot


class RenderError(QbotLabError):
    """Rendering or encoding cannot be done as asked."""


class RunRenderer:
    """Frames of a replayed run from the platoon model, with the robots posed as the run recorded them.

    Parameters
    ----------
    run : Run
        The run to show.
    width, height : int
        Frame size in pixels (even numbers: H.264 needs them).
    fps : float
        Frames per second of run time.
    camera : str
        One of :data:`CAMERAS`.
    follow : int, optional
        Keep the camera on this robot (0-based), 1.6 m away, instead of framing them all: close enough to see
        it turn.
    captions : sequence of str, optional
        One more overlay line per sample of the run (a decision, say).
    """

    def __init__(self, run: Run, width: int = 640, height: int = 480, fps: float = 30.0, camera: str = "track",
                 follow: int | None = None, captions=None):
        import mujoco

        from qbot_lab.sim.scene import robot_geometry, robot_prefix
        from qbot_lab.viz.replay import platoon_model

        if camera not in CAMERAS:
            raise RenderError(f"unknown camera {camera!r}; known: {', '.join(CAMERAS)}")
        for name, value in (("width", width), ("height", height)):
            if not 16 <= value <= 4096 or value % 2:
                raise RenderError(f"{name} must be an even number of pixels between 16 and 4096, got {value}")
        self.model = platoon_model(run)
        self.model.vis.global_.offwidth = max(width, self.model.vis.global_.offwidth)
        self.model.vis.global_.offheight = max(height, self.model.vis.global_.offheight)
        self.model.vis.quality.offsamples = 0
        # cylinders of 20 facets and spheres of 3 stacks: MuJoCo's 28 x 16 drew the robots' look in as many
        # triangles again as the whole scene had before it, which software rendering pays for vertex by vertex
        self.model.vis.quality.numslices, self.model.vis.quality.numstacks = 20, 3
        self.data = mujoco.MjData(self.model)
        self.replay = Replay.of(run, fps)
        self.run, self.width, self.height, self.fps, self.camera_name = run, width, height, fps, camera
        if follow is not None and not 0 <= follow < run.robots:
            raise RenderError(f"follow must name one of the run's {run.robots} robots (0-based), got {follow}")
        if captions is not None and len(captions) != run.samples:
            raise RenderError(f"captions need one line per sample ({run.samples}), got {len(captions)}")
        self.follow, self.captions = follow, captions
        geometry = robot_geometry(self.model, robot_prefix(0))
        self._wheels = self.replay.wheel_angles(geometry.wheel_radius, geometry.track)
        self._root = [self.model.joint(f"{robot_prefix(i)}root").qposadr[0] for i in range(run.robots)]
        self._wheel_adr = [[self.model.joint(f"{robot_prefix(i)}{w}").qposadr[0] for w in ("left_wheel",
                                                                                             "right_wheel")]
                           for i in range(run.robots)]
        self._z = [float(self.model.qpos0[adr + 2]) for adr in self._root]
        try:
            self.renderer = mujoco.Renderer(self.model, height, width)
        except Exception as exc:  # no EGL/OSMesa context: say which backend failed
            raise RenderError(f"cannot open an offscreen OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}; "
                              "it must be set before mujoco is first imported): "
                              f"{' '.join(str(exc).split())[:160]}") from None
        self.cam = mujoco.MjvCamera()
        self.cam.azimuth, self.cam.elevation = CAMERAS[camera]
        self._mujoco = mujoco

    @property
    def frames(self) -> int:
        return self.replay.frames

    def pose(self, frame: int) -> None:
        """Put every robot where the run had it at ``frame`` and aim the camera."""
        mujoco = self._mujoco
        for i, adr in enumerate(self._root):
            x, y, heading = self.replay.poses[i, frame]
            self.data.qpos[adr : adr + 7] = [x, y, self._z[i], np.cos(heading / 2), 0.0, 0.0, np.sin(heading / 2)]
            self.data.qpos[self._wheel_adr[i]] = self._wheels[i, frame]
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # the lights follow the kinematics
        if self.follow is not None:
            self.cam.lookat[:] = [*self.replay.poses[self.follow, frame, :2], 0.15]
            self.cam.distance = _FOLLOW_DISTANCE
            return
        xy = self.replay.poses[:, frame, :2]
        self.cam.lookat[:] = [*(0.5 * (xy.min(axis=0) + xy.max(axis=0))), 0.5 * _HEIGHT]
        self.cam.distance = self._fitting_distance(xy)

    def _fitting_distance(self, xy: np.ndarray) -> float:
        """The smallest camera distance (m) at which every robot (a box of its radius and height around each of
        ``xy``, (robots, 2) in m) lies inside the frame with its margin, for the camera's angles and lookat."""
        az, el = np.radians(self.cam.azimuth), np.radians(self.cam.elevation)
        forward = np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
        up = np.array([-np.cos(az) * np.sin(el), -np.sin(az) * np.sin(el), np.cos(el)])
        right = np.cross(forward, up)
        corners = np.array([[dx, dy, dz] for dx in (-_RADIUS, _RADIUS) for dy in (-_RADIUS, _RADIUS)
                            for dz in (0.0, _HEIGHT)])
        points = (np.c_[xy, np.zeros(len(xy))][:, None, :] + corners[None]).reshape(-1, 3) - self.cam.lookat
        focal = 0.5 * self.height / np.tan(np.radians(_FOVY / 2))  # pixels
        half = np.array([0.5 * self.width, 0.5 * self.height]) - _MARGIN * self.height  # pixels from the centre
        # a point at (x, y) across the view and z along it is inside where |x, y| focal <= half (z + distance)
        across = np.abs(np.c_[points @ right, points @ up]) * focal / half
        return float(np.max(across.max(axis=1) - points @ forward))

    def _update(self, segmentation: bool = False) -> None:
        flags = self._mujoco.mjtRndFlag
        self.renderer.update_scene(self.data, self.cam)
        for flag in (flags.mjRND_SHADOW, flags.mjRND_REFLECTION, flags.mjRND_SKYBOX):
            self.renderer.scene.flags[flag] = 0
        if segmentation:
            self.renderer.enable_segmentation_rendering()
        else:
            self.renderer.disable_segmentation_rendering()

    def frame(self, frame: int, overlay: bool = True) -> np.ndarray:
        """The picture of ``frame``: (height, width, 3) uint8 RGB."""
        self.pose(frame)
        self._update()
        image = self.renderer.render()
        return self._overlay(image, frame) if overlay else image

    def segmentation(self, frame: int) -> np.ndarray:
        """Per pixel, the id of the geom drawn there (-1 for none), (height, width)."""
        self.pose(frame)
        self._update(segmentation=True)
        ids = self.renderer.render()[..., 0].copy()
        self.renderer.disable_segmentation_rendering()
        return ids

    def project(self, point: np.ndarray) -> tuple[float, float]:
        """Pixel (column, row) of a world point in the last rendered view (call after :meth:`frame`)."""
        cam = self.renderer.scene.camera[0]
        pos, forward, up = np.array(cam.pos), np.array(cam.forward), np.array(cam.up)
        right = np.cross(forward, up)
        d = np.asarray(point, dtype=float) - pos
        depth = d @ forward
        x, y = (d @ right) * cam.frustum_near / depth, (d @ up) * cam.frustum_near / depth
        height = cam.frustum_top - cam.frustum_bottom
        half_width = 0.5 * height * self.width / self.height  # left and right are set to match the aspect
        u = (x - (cam.frustum_center - half_width)) / (2 * half_width)
        v = (y - cam.frustum_bottom) / height
        return u * self.width, (1.0 - v) * self.height

    def robot_point(self, robot: int, frame: int) -> np.ndarray:
        """A world point on robot ``robot`` (0-based) at ``frame``: its centre, 0.1 m up."""
        x, y, _ = self.replay.poses[robot, frame]
        return np.array([x, y, 0.1])

    def _overlay(self, image: np.ndarray, frame: int) -> np.ndarray:
        import cv2

        t = float(self.replay.times[frame])
        name, location = fault_at(self.run, t)
        lines = [f"t = {t:6.1f} s", f"fault: {name}" + (f" at {location}" if location else "")]
        lines += [f"qbot{i + 1}: {self.replay.v[i, frame]:+.3f} m/s" for i in range(self.run.robots)]
        if self.captions is not None:
            sample = min(int(np.searchsorted(self.run.t, t + 1e-9)) - 1, self.run.samples - 1)
            lines.append(self.captions[max(sample, 0)])
        image = np.ascontiguousarray(image)
        scale = max(0.35, self.height / 1200)
        step = int(46 * scale)
        box_w, box_h = int(560 * scale), step * len(lines) + int(12 * scale)
        image[:box_h, :box_w] = (0.45 * image[:box_h, :box_w]).astype(np.uint8)
        for k, text in enumerate(lines):
            cv2.putText(image, text, (int(8 * scale), step * (k + 1) - int(6 * scale)), cv2.FONT_HERSHEY_SIMPLEX,
                        scale, (255, 255, 255), max(1, int(round(2 * scale))), cv2.LINE_AA)
        return image

    def close(self) -> None:
        self.renderer.close()


class PlotPanel:
    """Plots to show beside the video: the robots' speeds and, given a trained novice, its online class residual
    norms, drawn once with matplotlib; each frame gets a copy with a cursor at its time."""

    def __init__(self, run: Run, width: int, height: int, novice=None):
        from qbot_lab.figures import pyplot

        plt = pyplot()
        rows = 2 if novice is not None else 1
        fig, axes = plt.subplots(rows, 1, figsize=(width / 100, height / 100), dpi=100, sharex=True, squeeze=False)
        speed = axes[0, 0]
        for i in range(run.robots):
            speed.plot(run.t, run.v[i], lw=0.9, label=f"qbot{i + 1}", color=robot_colour(i))
        speed.set(ylabel="speed (m/s)", xlim=(run.t[0], run.t[-1]))
        speed.legend(fontsize=7, loc="upper right", ncol=run.robots)
        if novice is not None:
            norms = novice.class_norms(run)
            residual = axes[1, 0]
            for label, row in zip(novice.classes_, norms):
                residual.plot(run.t, row, lw=0.9, label=f"{label} networks")
            residual.set(ylabel="residual norm", yscale="log")
            residual.legend(fontsize=7, loc="upper right", ncol=len(novice.classes_))
        axes[-1, 0].set_xlabel("time (s)")
        fig.tight_layout()
        fig.canvas.draw()
        self.image = np.ascontiguousarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])
        left, right = (speed.transData.transform([(t, 0)])[0, 0] for t in (run.t[0], run.t[-1]))
        self._t0, self._scale = float(run.t[0]), (right - left) / float(run.t[-1] - run.t[0])
        self._left = left
        plt.close(fig)

    def at(self, t: float) -> np.ndarray:
        """The panel with a cursor at time ``t`` (s)."""
        import cv2

        image = self.image.copy()
        column = int(round(self._left + (t - self._t0) * self._scale))
        cv2.line(image, (column, 0), (column, image.shape[0] - 1), (200, 30, 30), 1)
        return image


def _encoder(path: Path, width: int, height: int, fps: float) -> tuple[Callable[[np.ndarray], None],
                                                                       Callable[[], None], str]:
    """(write frame, finish, codec): H.264 with imageio-ffmpeg's bundled ffmpeg, else OpenCV's mp4v."""
    try:
        import imageio_ffmpeg

        writer = imageio_ffmpeg.write_frames(str(path), (width, height), fps=fps, codec="libx264",
                                             pix_fmt_out="yuv420p", macro_block_size=2, quality=6,
                                             ffmpeg_log_level="error", output_params=["-preset", "veryfast"])
        writer.send(None)
        return writer.send, writer.close, "h264"
    except (ImportError, RuntimeError, OSError):
        import cv2

        video = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
        if not video.isOpened():
            raise RenderError(f"no video encoder could open {path}") from None
        return (lambda frame: video.write(np.ascontiguousarray(frame[..., ::-1]))), video.release, "mp4v"


def write_video(frames: Iterator[np.ndarray], count: int, path: Path, width: int, height: int, fps: float,
                progress: Callable[[int], None] | None = None) -> str:
    """Encode ``count`` RGB frames to ``path`` (written beside it first, renamed when complete); returns the
    codec used."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.part.mp4")
    write, finish, codec = _encoder(tmp, width, height, fps)
    try:
        for frame in frames:
            write(frame)
            if progress:
                progress(1)
        finish()
        os.replace(tmp, path)
    except BaseException:
        try:
            finish()
        except Exception:  # the encoder may already be broken: the partial file goes either way
            pass
        tmp.unlink(missing_ok=True)
        raise
    return codec
