"""A run in the browser with meshcat's viewer: a self-contained HTML file, or served on 127.0.0.1 only.

The robots are drawn from the platoon's MJCF (every visible box, cylinder and sphere of each robot, in its
colour), posed by the run's recorded poses as a meshcat animation at the run's sampling rate (three.js
interpolates between samples; the viewer's controls play, pause and scrub it).

The page is meshcat's viewer script (``meshcat/viewer/dist/main.min.js``, shipped in the meshcat wheel) with the
scene's commands inlined as base64 msgpack: it loads nothing from anywhere. ``serve`` puts that page on an HTTP
server bound to 127.0.0.1; meshcat's own ZMQ/websocket bridge (whose web server listens on every interface) is not
used.
"""

from __future__ import annotations

import base64
import http.server
import threading
from pathlib import Path

import numpy as np

from qbot_lab.errors import QbotLabError
from qbot_lab.runs import Run

__all__ = ["scene_commands", "run_html", "write_html", "serve", "ViewerError"]

_VISIBLE_GROUPS = 3  # MuJoCo draws geom groups 0, 1 and 2 by default


class ViewerError(QbotLabError):
    """The viewer cannot show a run as asked."""


def _pose(x: float, y: float, heading: float, z: float = 0.0) -> np.ndarray:
    c, s = np.cos(heading), np.sin(heading)
    return np.array([[c, -s, 0, x], [s, c, 0, y], [0, 0, 1, z], [0, 0, 0, 1.0]])


def _robot_geoms(run: Run) -> list[list[tuple[str, object, int, np.ndarray]]]:
    """Per robot, (name, meshcat geometry, colour, pose in the robot's frame) of every visible geom."""
    import mujoco
    from meshcat import geometry as g

    from qbot_lab.sim.scene import robot_prefix
    from qbot_lab.viz.replay import platoon_model

    model = platoon_model(run)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    y_to_z = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])  # meshcat cylinders lie on y
    robots = []
    for i in range(run.robots):
        root = model.body(f"{robot_prefix(i)}base").id
        world_root = np.eye(4)
        world_root[:3, :3], world_root[:3, 3] = data.xmat[root].reshape(3, 3), data.xpos[root]
        geoms = []
        for gid in range(model.ngeom):
            if model.geom_group[gid] >= _VISIBLE_GROUPS or model.body_rootid[model.geom_bodyid[gid]] != root:
                continue
            size, kind = model.geom_size[gid], model.geom_type[gid]
            local = np.eye(4)
            local[:3, :3], local[:3, 3] = data.geom_xmat[gid].reshape(3, 3), data.geom_xpos[gid]
            local = np.linalg.inv(world_root) @ local
            if kind == mujoco.mjtGeom.mjGEOM_BOX:
                shape = g.Box(list(2 * size))
            elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
                shape, local = g.Cylinder(2 * size[1], size[0]), local @ y_to_z
            elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
                shape = g.Sphere(size[0])
            else:
                continue
            rgba = model.mat_rgba[model.geom_matid[gid]] if model.geom_matid[gid] >= 0 else model.geom_rgba[gid]
            colour = int(rgba[0] * 255) << 16 | int(rgba[1] * 255) << 8 | int(rgba[2] * 255)
            name = model.geom(gid).name.removeprefix(robot_prefix(i)) or f"geom{gid}"
            geoms.append((name, shape, colour, local))
        robots.append(geoms)
    return robots


def scene_commands(run: Run) -> list[bytes]:
    """The meshcat commands (msgpack bytes) that draw the robots and animate them through the run."""
    import umsgpack
    from meshcat import geometry as g
    from meshcat.animation import Animation
    from meshcat.commands import SetAnimation, SetObject, SetProperty, SetTransform
    from meshcat.path import Path as MeshcatPath

    if run.pose.shape[1] < 2:
        raise ViewerError("the run has fewer than two samples: nothing to animate")
    rate = 1.0 / float(run.t[1] - run.t[0])
    root = MeshcatPath(("meshcat", "platoon"))
    commands = []
    for i, geoms in enumerate(_robot_geoms(run)):
        robot = root.append(f"qbot{i + 1}")
        for name, shape, colour, local in geoms:
            commands.append(SetObject(shape, g.MeshLambertMaterial(color=colour), robot.append(name)))
            commands.append(SetTransform(local, robot.append(name)))
        label = g.MeshBasicMaterial(map=g.ImageTexture(g.PngImage(_label_png(f"qbot{i + 1}"))), transparent=True)
        # its name on a thin upright card above it, facing the camera's side of the track
        commands.append(SetObject(g.Box([1.2, 0.001, 0.3]), label, robot.append("label")))
        commands.append(SetTransform(_pose(0.0, 0.0, 0.0, z=0.7), robot.append("label")))
    animation = Animation(default_framerate=rate)
    heading = np.unwrap(run.pose[..., 2], axis=1)
    for k in range(run.samples):
        for i in range(run.robots):
            animation.at_frame(_Here(root.append(f"qbot{i + 1}")), k).set_transform(
                _pose(run.pose[i, k, 0], run.pose[i, k, 1], heading[i, k]))
    commands.append(SetAnimation(animation, play=True, repetitions=1))
    # the platoon's starting centre at the viewer's origin (where its camera orbits), seen from the side and
    # above (meshcat's camera frame is y-up)
    centre = run.pose[:, 0, :2].mean(axis=0)
    span = float(np.ptp(run.pose[:, 0, 0])) + 1.0
    commands.append(SetTransform(_pose(-centre[0], -centre[1], 0.0), root))
    commands.append(SetProperty("position", [0.0, 0.5 * span, 0.8 * span],
                                MeshcatPath(("Cameras", "default", "rotated", "<object>"))))
    return [umsgpack.packb(command.lower()) for command in commands]


def _label_png(text: str) -> bytes:
    """``text`` in black on a transparent 400 x 100 px PNG: a robot's name tag."""
    import cv2

    image = np.zeros((100, 400, 4), dtype=np.uint8)
    (width, height), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 2.2, 5)
    cv2.putText(image, text, ((400 - width) // 2, (100 + height) // 2), cv2.FONT_HERSHEY_SIMPLEX, 2.2,
                (0, 0, 0, 255), 5, cv2.LINE_AA)
    return cv2.imencode(".png", image)[1].tobytes()


class _Here:
    """What :meth:`meshcat.animation.Animation.at_frame` needs of a visualizer: its path."""

    def __init__(self, path):
        self.path = path


def run_html(run: Run, title: str = "qbot_lab run") -> str:
    """A self-contained HTML page (meshcat's viewer and the animated run, nothing external)."""
    import html
    from importlib.resources import files

    script = files("meshcat").joinpath("viewer/dist/main.min.js")
    if not script.is_file():
        raise ViewerError(f"meshcat's viewer script is missing ({script}); reinstall meshcat")
    payloads = ",\n".join(f'"{base64.b64encode(c).decode()}"' for c in scene_commands(run))
    fault = run.meta.get("fault", {})
    caption = f"{run.label}" + (f" at {fault['location']}" if fault.get("location") else "")
    return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#caption {{ position: absolute; left: 12px; bottom: 12px; font: 14px sans-serif; color: #eee; }}</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="caption">{html.escape(caption)}: seed {run.meta.get('seed')}, {run.t[-1]:.0f} s</div>
<script>
{script.read_text(encoding="utf-8")}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var commands = [
{payloads}
];
for (const text of commands) {{
  const raw = atob(text);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  viewer.handle_command_bytearray(bytes);
}}
</script>
</body>
</html>
"""


def serve(page: str, port: int = 0) -> http.server.ThreadingHTTPServer:
    """Serve ``page`` at ``http://127.0.0.1:PORT/`` from a background thread (``port`` 0: any free one);
    loopback only. Call ``shutdown()`` on the result to stop."""
    body = page.encode("utf-8")

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 - http.server's hook
            if self.path not in ("/", "/index.html"):
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):  # quiet: the command prints the address once
            pass

    try:
        server = http.server.ThreadingHTTPServer(("127.0.0.1", port), Handler)
    except OSError as exc:
        raise ViewerError(f"cannot listen on 127.0.0.1:{port}: {exc.strerror}") from None
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def write_html(run: Run, path: Path) -> None:
    """Write :func:`run_html` to ``path`` atomically."""
    from qbot_lab.runs import write_bytes

    write_bytes(Path(path), run_html(run).encode("utf-8"))
