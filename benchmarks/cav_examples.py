"""The CAV platoon's Section 7 example over several training seeds and example seeds: per method, the share of the
example's windows whose lowest residual is the fault (``qbot-lab cav example``'s ``example.json``), per segment
too, as mean [range] over every (model, example seed) pair.

    for S in 0 1 2 3 4; do for E in 0 1 2 3 4; do
      qbot-lab cav example --train s$S/train --model s$S/model --seed $E --out s$S/ex$E; done; done
    python benchmarks/cav_examples.py --examples s*/ex* --out cav_examples.json

Prints a markdown table and writes the per-example figures to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from qbot_lab.runs import write_bytes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--examples", type=Path, nargs="+", required=True, help="cav example folders")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    found = {}
    for folder in args.examples:
        try:
            results = json.loads((folder / "example.json").read_text())
        except (OSError, json.JSONDecodeError) as exc:
            sys.exit(f"error: cannot read {folder / 'example.json'}: {exc}")
        found[str(folder)] = {method: {"windows": r["window_accuracy"],
                                       **{s["class"]: s["accuracy"] for s in r["segments"]}}
                              for method, r in results.items()}
    write_bytes(args.out, json.dumps({"examples": found}, indent=1).encode())
    methods = list(next(iter(found.values())))
    columns = list(next(iter(found.values()))[methods[0]])
    print(f"{len(found)} examples\n")
    print(f"| method | {' | '.join(columns)} | examples under 95 % |")
    print(f"|---|{'---|' * (len(columns) + 1)}")
    for method in methods:
        cells = []
        for column in columns:
            values = 100 * np.array([f[method][column] for f in found.values() if method in f])
            cells.append(f"{values.mean():.1f} [{values.min():.1f}-{values.max():.1f}]")
        under = [name for name, f in found.items() if method in f and f[method]["windows"] < 0.95]
        print(f"| {method} | {' | '.join(cells)} | {len(under)}: {', '.join(under) or '-'} |")


if __name__ == "__main__":
    main()
