"""The closed loop over several seed sets side by side: per driver and class, the spacing RMS (mean), the share of
correct held decisions (mean [range]) and the runs in which a mitigation was ordered (summed), from each seed
set's ``qbot-lab closed-loop`` folder.

    python benchmarks/loop_seed_sets.py --loops loop0 loop1 loop2 --out closed_loop_lab.json

Prints a markdown table (on healthy platoons every mitigation is a false one) and writes the per-seed scores and
the settings each study was asked with to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from qbot_lab.runs import write_bytes


def read(folder: Path) -> dict:
    """A study's ``closed_loop.json`` (one line and exit 2 where it is missing or not JSON)."""
    path = folder / "closed_loop.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        sys.exit(f"error: {path}: {exc}")


def cell(scores: list[dict]) -> str:
    """One driver and class over the seed sets: mean spacing RMS / correct decisions, mean [range] / mitigated."""
    correct = 100 * np.array([s["correct_decisions"] for s in scores])
    spread = "" if len(scores) < 2 else f" [{correct.min():.1f}-{correct.max():.1f}]"
    rms = np.mean([s["spacing_rms"] for s in scores])
    return f"{rms:.3f} m / {correct.mean():.1f} %{spread} / {sum(s['mitigated'] for s in scores)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loops", type=Path, nargs="+", required=True, help="closed-loop study folders")
    parser.add_argument("--out", type=Path, help="write the per-seed scores here (JSON)")
    args = parser.parse_args()
    studies = [read(folder) for folder in args.loops]
    classes, drivers = studies[0]["classes"], list(studies[0]["drivers"])
    if any(s["classes"] != classes or list(s["drivers"]) != drivers for s in studies):
        sys.exit("error: the studies ran different classes or drivers")
    runs = sum(s["per_class"] for s in studies)
    names = ["healthy" if label == "none" else label for label in classes]
    print(f"spacing RMS / correct decisions, mean [range] / runs mitigated, of {runs}\n")
    print("| driver | " + " | ".join(names) + " |")
    print("|---" * (len(classes) + 1) + "|")
    for name in drivers:
        row = [cell([s["drivers"][name][label] for s in studies]) for label in classes]
        print(f"| `{name}` | " + " | ".join(row) + " |")
    if args.out:
        settings = ("per_class", "seed", "hold_s", "latch", "lab_scale", "detectors", "zoo")
        data = {"studies": [{"folder": str(folder), **{k: s[k] for k in settings if k in s}, "drivers": s["drivers"]}
                            for folder, s in zip(args.loops, studies)], "classes": classes}
        write_bytes(args.out, json.dumps(data, indent=1).encode())
        print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
