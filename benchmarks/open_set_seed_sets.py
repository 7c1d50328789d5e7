"""Mean and range over seed sets of ``qbot-lab open-set`` results, the tables of docs/results.md's open-set section.

    python benchmarks/open_set_seed_sets.py --lab OPEN0 OPEN1 OPEN2 --design OPEN0D OPEN1D OPEN2D \\
        --out docs/results/open_set.json

Each folder is one seed set's ``qbot-lab open-set --model M --train D0 --seed S`` output: ``--lab`` with
``--commission-per-class 50``, ``--design`` with ``--lab-scale 0`` (or a CAV model's, on its one tier); either may
be left out. Writes the aggregate JSON and prints the tables.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from qbot_lab.runs import write_bytes

SHOWN = {"transmissibility_extended": "extended expert", "novice_d0": "D0 novice", "dagger": "DAgger novice",
         "rf": "RF"}


def stats(values) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    return {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}


def aggregate(folders: list[Path]) -> dict:
    results = [json.loads((folder / "open_set.json").read_text()) for folder in folders]
    rows = {}
    for row, methods in results[0]["rows"].items():
        rows[row] = {}
        for method, first in methods.items():
            blocks = [r["rows"][row][method] for r in results]
            rows[row][method] = {
                "known": {k: stats([b["known"][k] for b in blocks]) for k in ("closed_accuracy", "accuracy",
                                                                                "coverage")},
                "zoo": {z: {k: stats([b["zoo"][z][k] for b in blocks]) for k in ("unknown", "auroc")}
                        for z in first["zoo"]}}
    return {"seeds": [r["seed"] for r in results], "alpha": results[0]["alpha"], "rows": rows}


def table(block: dict) -> str:
    def pct(s):
        return f"{100 * s['mean']:.0f} [{100 * s['min']:.0f}-{100 * s['max']:.0f}]"

    zoo = list(next(iter(block.values()))["zoo"])
    lines = ["| method | known: accuracy closed / with unknown | coverage | " + " | ".join(zoo) + " |",
             "|---|---|---|" + "---|" * len(zoo)]
    for method, name in SHOWN.items():
        b = block[method]
        cells = [f"{pct(b['zoo'][z]['unknown'])}, {b['zoo'][z]['auroc']['mean']:.2f}" for z in zoo]
        lines.append(f"| {name} | {pct(b['known']['closed_accuracy'])} / {pct(b['known']['accuracy'])} | "
                     f"{pct(b['known']['coverage'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--lab", type=Path, nargs="+", default=[])
    parser.add_argument("--design", type=Path, nargs="+", default=[])
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if not (args.lab or args.design):
        parser.error("give --lab or --design folders")
    tiers = {name: aggregate(folders) for name, folders in (("lab", args.lab), ("design", args.design)) if folders}
    write_bytes(args.out, json.dumps(tiers, indent=1).encode())
    if "design" in tiers:
        print("Same protocol (design tier, training-tier calibration):\n")
        print(table(tiers["design"]["rows"]["training"]))
    if "lab" in tiers:
        print("\nPaper protocol, commissioned:\n")
        print(table(tiers["lab"]["rows"]["commissioned"]))
        coverage = {m: b["known"]["coverage"] for m, b in tiers["lab"]["rows"]["training"].items()}
        print("\nPaper protocol, training-tier calibration, coverage of the known lab runs:",
              ", ".join(f"{m} {100 * c['mean']:.0f} %" for m, c in coverage.items()))


if __name__ == "__main__":
    main()
