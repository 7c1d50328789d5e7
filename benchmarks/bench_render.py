"""Offscreen rendering speed: frames per second at 640 x 480 of a 50 s run, rendering alone and the whole
``qbot-lab render`` path (pose, render, overlay, H.264 encode), medians over repeats.

    python benchmarks/bench_render.py [--width 640 --height 480 --frames 300 --repeats 5]

Target: at least 60 frames/s on a 2-core CPU (software rendering through EGL).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from qbot_lab.sim.config import ExperimentConfig
from qbot_lab.sim.experiment import simulate
from qbot_lab.viz.render import RunRenderer, write_video


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    (run,) = simulate(ExperimentConfig().replace(fault={"name": "motor"}), [2])
    renderer = RunRenderer(run, args.width, args.height, fps=30.0)
    frames = range(min(args.frames, renderer.frames))
    render_only, whole = [], []
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(args.repeats):
            start = time.perf_counter()
            for k in frames:
                renderer.frame(k, overlay=False)
            render_only.append(len(frames) / (time.perf_counter() - start))
            start = time.perf_counter()
            write_video((renderer.frame(k) for k in frames), len(frames), Path(folder) / "bench.mp4", args.width,
                        args.height, 30.0)
            whole.append(len(frames) / (time.perf_counter() - start))
    renderer.close()
    print(f"{args.width}x{args.height}, {len(frames)} frames, medians of {args.repeats} "
          f"(spread {min(whole):.0f}-{max(whole):.0f} frames/s for the whole path):")
    print(f"  render only                      {statistics.median(render_only):6.1f} frames/s")
    print(f"  pose + render + overlay + H.264  {statistics.median(whole):6.1f} frames/s  (target >= 60)")


if __name__ == "__main__":
    main()
