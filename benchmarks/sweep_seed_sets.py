"""Sweeps of several seed sets side by side: per method and value, the accuracy and one class' accuracy as
mean [range] over the ``sweep.json`` files of ``qbot-lab sweep`` run once per seed set on the same axis and values.

    python benchmarks/sweep_seed_sets.py --sweeps r0/short r1/short r2/short --class delay --out short.json

Prints a markdown table and writes the per-seed figures with their mean and range to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from qbot_lab.runs import write_bytes


def read_sweep(folder: Path) -> dict:
    """A finished ``sweep.json`` of ``folder`` (one line and exit 2 where it is missing or unfinished)."""
    path = folder / "sweep.json"
    try:
        sweep = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        sys.exit(f"error: cannot read {path}: {exc}")
    if not sweep.get("complete"):
        sys.exit(f"error: {path} is not finished (run its qbot-lab sweep again)")
    return sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sweeps", type=Path, nargs="+", required=True, help="sweep folders, one per seed set")
    parser.add_argument("--class", dest="label", default=None, help="a class whose accuracy is shown beside")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    sweeps = [read_sweep(folder) for folder in args.sweeps]
    axis, values = sweeps[0]["axis"], sweeps[0]["values"]
    if any(s["axis"] != axis or s["values"] != values for s in sweeps):
        sys.exit("error: the sweeps differ in their axis or values")

    def spread(cells: list[float]) -> dict:
        return {"per_seed_set": cells, "mean": float(np.mean(cells)), "low": min(cells), "high": max(cells)}

    summary: dict = {"axis": axis, "values": values, "sweeps": [str(f) for f in args.sweeps], "class": args.label,
                     "methods": {}}
    for key in sweeps[0]["methods"]:
        rows = []
        for i in range(len(values)):
            row = {"accuracy": spread([s["methods"][key]["accuracy"][i] for s in sweeps])}
            if args.label:
                row[args.label] = spread([s["methods"][key]["per_class"][i][args.label] for s in sweeps])
            rows.append(row)
        summary["methods"][key] = rows
    write_bytes(args.out, json.dumps(summary, indent=1).encode())

    def cell(x: dict) -> str:
        return f"{100 * x['mean']:.1f} [{100 * x['low']:.1f}-{100 * x['high']:.1f}]"

    shown = f"accuracy / {args.label}" if args.label else "accuracy"
    print(f"{axis}, {len(sweeps)} seed sets, {shown}, mean [range] %\n")
    print("| method | " + " | ".join(str(v) for v in values) + " |")
    print("|---" * (len(values) + 1) + "|")
    for key, rows in summary["methods"].items():
        print(f"| {key} | " + " | ".join(cell(r["accuracy"]) + (f" / {cell(r[args.label])}" if args.label else "")
                                        for r in rows) + " |")


if __name__ == "__main__":
    main()
