"""Watching runs: offscreen video (frame count, size, content, robots where the run says), the meshcat HTML
export in headless Chromium, the loopback-only server, and bad input."""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import urllib.request
import zipfile

import numpy as np
import pytest

from qbot_lab.cli import main
from qbot_lab.runs import save_run
from qbot_lab.sim.experiment import simulate
from qbot_lab.viz.render import RenderError, RunRenderer
from qbot_lab.viz.replay import robot_colour
from qbot_lab.viz.viewer import run_html, serve

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def run_file(tmp_path_factory, config):
    (run,) = simulate(config.replace(sim={"duration": 10.0}, fault={"name": "motor"}), [4])
    path = tmp_path_factory.mktemp("render") / "run.npz"
    save_run(run, path)
    return path, run


def _read_video(path):
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    return meta, [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]


def test_a_10_s_run_renders_to_an_mp4_with_robots_where_the_run_says(run_file, tmp_path, capsys):
    path, run = run_file
    video = tmp_path / "run.mp4"
    assert main(["render", str(path), "--out", str(video), "--width", "320", "--height", "240", "--fps", "10"]) == 0
    assert "(h264)" in capsys.readouterr().out
    meta, frames = _read_video(video)
    assert meta["size"] == (320, 240) and meta["fps"] == 10 and meta["codec"].startswith("h264")
    assert len(frames) == 101  # 10 s at 10 frames/s, both ends
    for frame in frames[::25]:
        assert frame.std() > 20 and 40 < frame.mean() < 235  # neither blank nor saturated
    assert np.abs(frames[0][30:, :].astype(int) - frames[-1][30:, :]).mean() > 0.5  # the robots moved

    renderer = RunRenderer(run, 320, 240, fps=10)
    try:
        root_of = renderer.model.body_rootid[renderer.model.geom_bodyid]
        for k in (0, 50, 100):
            raw = renderer.frame(k)
            seen = renderer.segmentation(k)
            for robot in range(run.robots):
                col, row = (int(round(c)) for c in renderer.project(renderer.robot_point(robot, k)))
                assert 0 <= col < 320 and 0 <= row < 240
                patch = seen[max(row - 2, 0) : row + 3, max(col - 2, 0) : col + 3]
                ids = patch[patch >= 0]
                root = renderer.model.body(f"qbot{robot + 1}/base").id
                assert np.any(root_of[ids] == root), (k, robot)  # the robot's own geoms are drawn there
                window = np.s_[max(row - 3, 0) : row + 4, max(col - 3, 0) : col + 4]
                assert np.abs(frames[k][window].astype(int) - raw[window]).mean() < 12  # and the video shows it
    finally:
        renderer.close()


def test_the_default_view_shows_every_robot_at_least_40_px_tall_in_its_colour(run_file):
    _, run = run_file
    renderer = RunRenderer(run)  # 640 x 480, the track camera
    model = renderer.model
    try:
        for k in (0, renderer.frames // 2, renderer.frames - 1):
            image, seen = renderer.frame(k, overlay=False), renderer.segmentation(k)
            for robot in range(run.robots):
                prefix = f"qbot{robot + 1}/"
                mine = [g for g in range(model.ngeom) if model.body(model.geom_bodyid[g]).name.startswith(prefix)]
                rows, cols = np.nonzero(np.isin(seen, mine))
                assert rows.max() - rows.min() + 1 >= 40, (k, robot, rows.max() - rows.min() + 1)
                assert 0 < rows.min() and rows.max() < 479 and 0 < cols.min() and cols.max() < 639  # in view
                marker = np.isin(seen, [model.geom(f"{prefix}look_marker").id])
                want = np.array([int(robot_colour(robot)[i : i + 2], 16) for i in (1, 3, 5)])
                hue = image[marker].mean(axis=0)  # lit, so brighter or darker: compare the direction
                assert np.dot(hue, want) / np.linalg.norm(hue) / np.linalg.norm(want) > 0.95, (robot, hue)
    finally:
        renderer.close()


def test_the_look_changes_no_physics(config):
    from qbot_lab.sim.testbed import Testbed
    from qbot_lab.viz.replay import platoon_model

    (run,) = simulate(config.replace(sim={"duration": 1.0}), [1])
    dressed, simulated = platoon_model(run), Testbed(config).model
    assert dressed.ngeom > simulated.ngeom
    look = [g for g in range(dressed.ngeom) if "look_" in dressed.geom(g).name]
    assert look and all(dressed.geom_contype[g] == dressed.geom_conaffinity[g] == 0 for g in look)
    for i in range(run.robots):
        for part in ("base", "left_wheel", "right_wheel", "frame"):
            name = f"qbot{i + 1}/{part}"
            assert dressed.body(name).subtreemass == pytest.approx(simulated.body(name).subtreemass, abs=0)
            assert np.array_equal(dressed.body(name).inertia, simulated.body(name).inertia)


def test_render_rejects_bad_sizes_and_cameras(run_file):
    _, run = run_file
    with pytest.raises(RenderError, match="even number"):
        RunRenderer(run, 321, 240)
    with pytest.raises(RenderError, match="unknown camera"):
        RunRenderer(run, camera="drone")


def _screenshot(page, folder):
    """Headless Debian Chromium (software WebGL, no network, a fresh profile): the page at 800 x 600, BGR."""
    import cv2

    shot = folder / f"{page.stem}.png"
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
                    "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
                    "--disable-background-networking", "--disable-component-update", "--disable-sync",
                    f"--user-data-dir={folder / 'profile'}", "--window-size=800,600",
                    "--virtual-time-budget=4000", f"--screenshot={shot}", page.as_uri()],
                   check=True, capture_output=True, timeout=120)
    return cv2.imread(str(shot))


def test_html_export_is_self_contained_and_renders_webgl_in_chromium(run_file, tmp_path):
    path, run = run_file
    page = tmp_path / "run.html"
    assert main(["view", str(path), "--html", str(page)]) == 0
    text = page.read_text()
    assert not re.search(r"""<(script|link|img|iframe)[^>]*(src|href)\s*=""", text)
    urls = set(re.findall(r"""https?://[^\s"'<>)]+""", text))
    assert urls <= {"http://www.w3.org/1999/xhtml"}, urls  # an XML namespace name, never fetched
    if CHROMIUM is None:
        pytest.skip("Debian chromium is not installed (.ci/run installs it)")
    image = _screenshot(page, tmp_path)
    assert image.shape[:2] == (600, 800)
    canvas = image[40:560]  # below meshcat's control bar, above the caption
    assert canvas.std() > 10  # the WebGL background gradient and grid were drawn
    dark = np.all(canvas < 60, axis=-1).sum()
    assert dark > 30, dark  # the robots' dark wheels and sensor heads: nothing else in the scene is that dark


def test_an_empty_scene_shows_no_robots_in_chromium(run_file, tmp_path):
    """The control for the test above: the same page with the robots' commands removed has no dark pixels."""
    if CHROMIUM is None:
        pytest.skip("Debian chromium is not installed (.ci/run installs it)")
    _, run = run_file
    text = run_html(run)
    start = text.index("var commands = [") + len("var commands = [")
    end = text.index("\n];", start)
    page = tmp_path / "empty.html"
    page.write_text(text[:start] + text[end:])
    canvas = _screenshot(page, tmp_path)[40:560]
    assert np.all(canvas < 60, axis=-1).sum() <= 30


def _listening(port: int) -> set[str]:
    """Local addresses listening on TCP ``port``, from /proc/net/tcp (IPv4) and tcp6."""
    found = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(name):
            continue
        for line in open(name).read().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.rsplit(":", 1)
            if state == "0A" and int(hex_port, 16) == port:
                found.add(address)
    return found


def test_server_listens_on_loopback_only(run_file):
    _, run = run_file
    server = serve("<html>hello</html>", port=0)
    try:
        host, port = server.server_address[:2]
        assert host == "127.0.0.1"
        assert _listening(port) == {"0100007F"}  # 127.0.0.1, and no other interface
        assert urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5).read() == b"<html>hello</html>"
        others = {info[4][0] for info in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
        for address in others - {"127.0.0.1", "127.0.1.1"}:
            with pytest.raises(OSError):
                socket.create_connection((address, port), timeout=2).close()
    finally:
        server.shutdown()
        server.server_close()


def test_view_command_serves_on_loopback(run_file):
    path, _ = run_file
    process = subprocess.Popen([sys.executable, "-m", "qbot_lab", "view", str(path), "--port", "0"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = process.stdout.readline()
        port = int(re.search(r"http://127\.0\.0\.1:(\d+)/", line).group(1))
        assert _listening(port) == {"0100007F"}
        page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).read().decode()
        assert "MeshCat.Viewer" in page and "handle_command_bytearray" in page
    finally:
        process.terminate()
        process.wait(timeout=10)


def _schema_99(path, out):
    with zipfile.ZipFile(path) as archive:
        arrays = {name[:-4]: np.load(io.BytesIO(archive.read(name))) for name in archive.namelist()}
    meta = json.loads(str(arrays["meta"]))
    arrays["meta"] = np.array(json.dumps({**meta, "schema_version": 99}))
    np.savez_compressed(out, **arrays)


@pytest.mark.parametrize("command", ["render", "view"])
@pytest.mark.parametrize("problem, message", [("missing", "run file not found"),
                                              ("schema", "schema version 99"),
                                              ("unwritable", "does not exist")])
def test_bad_input_is_one_line_and_writes_nothing(run_file, tmp_path, command, problem, message):
    path, _ = run_file
    source = {"missing": tmp_path / "nope.npz", "schema": tmp_path / "old.npz", "unwritable": path}[problem]
    if problem == "schema":
        _schema_99(path, source)
    folder = tmp_path / ("no-such-folder" if problem == "unwritable" else "out")
    folder.mkdir(exist_ok=True) if problem != "unwritable" else None
    target = folder / ("v.mp4" if command == "render" else "v.html")
    flag = "--out" if command == "render" else "--html"
    result = subprocess.run([sys.executable, "-m", "qbot_lab", command, str(source), flag, str(target)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not target.exists() and (not folder.exists() or not any(folder.iterdir()))


def test_side_by_side_puts_the_plots_beside_the_video(run_file, tmp_path):
    path, _ = run_file
    video = tmp_path / "sbs.mp4"
    assert main(["render", str(path), "--out", str(video), "--width", "320", "--height", "240", "--fps", "5",
                 "--side-by-side"]) == 0
    meta, frames = _read_video(video)
    assert meta["size"] == (640, 240) and len(frames) == 51
    plots = frames[25][:, 320:]
    assert plots.std() > 20  # curves and axes drawn
    assert np.abs(frames[0][:, 320:].astype(int) - frames[50][:, 320:]).max() > 100  # the cursor moved
