"""``qbot-lab render`` and ``qbot-lab view``: watching a run."""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

from qbot_lab.cli.args import duration
from qbot_lab.errors import QbotLabError


def register(commands) -> None:
    """Add this group's commands to the ``qbot-lab`` subparsers."""
    from qbot_lab.viz.render import CAMERAS

    render = commands.add_parser("render", help="render a run file to an mp4 video (offscreen)")
    render.add_argument("run", type=Path, help="run file (.npz)")
    render.add_argument("--out", type=Path, required=True, help="video file (.mp4)")
    render.add_argument("--width", type=int, default=640, help="pixels (even; default 640)")
    render.add_argument("--height", type=int, default=480, help="pixels (even; default 480)")
    render.add_argument("--fps", type=duration, default=30.0, help="frames per second of run time (default 30)")
    render.add_argument("--camera", choices=CAMERAS, default="track",
                        help="view; every one follows the robots and keeps all in frame (default track)")
    render.add_argument("--side-by-side", action="store_true",
                        help="show the speeds (and, with --model, the online residual norms) beside the video")
    render.add_argument("--model", type=Path, help="trained model folder whose DAgger novice's norms to plot")
    render.set_defaults(handler=render_command)

    view = commands.add_parser("view", help="show a run in the browser (meshcat), served on 127.0.0.1 or as HTML")
    view.add_argument("run", type=Path, help="run file (.npz)")
    view.add_argument("--html", type=Path, help="write a self-contained HTML file here instead of serving")
    view.add_argument("--port", type=int, default=7000, help="port on 127.0.0.1 (default 7000; 0: any free one)")
    view.set_defaults(handler=view_command)


def render_command(args: argparse.Namespace) -> None:
    import numpy as np
    from tqdm import tqdm

    from qbot_lab.runs import check_writable, load_run
    from qbot_lab.viz.render import PlotPanel, RunRenderer, write_video

    run = load_run(args.run)
    out = check_writable(args.out)
    if args.model is not None and not args.side_by_side:
        raise QbotLabError("--model only applies with --side-by-side")
    renderer = RunRenderer(run, args.width, args.height, args.fps, args.camera)
    frames = (renderer.frame(k) for k in range(renderer.frames))
    width = args.width
    if args.side_by_side:
        from qbot_lab.diagnosis.novice.causal import Novice

        novice = Novice.load(args.model) if args.model is not None else None
        panel = PlotPanel(run, args.width, args.height, novice)
        frames = (np.hstack([frame, panel.at(t)]) for frame, t in zip(frames, renderer.replay.times))
        width = 2 * args.width
    start = time.perf_counter()
    try:
        with tqdm(total=renderer.frames, unit="frame", desc="render", disable=None, leave=False) as bar:
            codec = write_video(frames, renderer.frames, out, width, args.height, args.fps, progress=bar.update)
    finally:
        renderer.close()
    wall = time.perf_counter() - start
    print(f"{renderer.frames} frames of {width}x{args.height} at {args.fps:g} fps ({codec}) in {wall:.1f} s "
          f"({renderer.frames / wall:.0f} frames/s); saved {out}")


def view_command(args: argparse.Namespace) -> None:
    from qbot_lab.runs import check_writable, load_run
    from qbot_lab.viz.viewer import run_html, serve, write_html

    run = load_run(args.run)
    if args.html is not None:
        write_html(run, check_writable(args.html))
        print(f"wrote {args.html} (self-contained; open it in a browser)")
        return
    if not 0 <= args.port <= 65535:
        raise QbotLabError(f"--port must be between 0 and 65535, got {args.port}")
    server = serve(run_html(run, title=args.run.name), args.port)
    host, port = server.server_address[:2]
    print(f"serving {args.run} at http://{host}:{port}/ (this machine only); Ctrl-C stops", flush=True)
    try:
        threading.Event().wait()
    finally:
        server.shutdown()
