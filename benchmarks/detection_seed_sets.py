"""Detection over several seed sets side by side: per protocol, set of detectors and method, the false alarms, the
detections, the delays and the four-class accuracy of each seed set's reproduction (``qbot-lab reproduce
--detection``), and of ``qbot-lab evaluate --out`` files scored on the same runs (the commissioned row).

    python benchmarks/detection_seed_sets.py --reproductions r0 r1 r2 \
        --evaluations eval_lab0.json eval_lab1.json eval_lab2.json --out detection.json

Prints a markdown table per protocol and writes the per-seed figures (the ROC curves left out, their areas kept)
to ``--out`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from qbot_lab.runs import write_bytes

#: The sets of an ``evaluate`` file, by the name they get here.
EVALUATED = {"training tier": "detection", "commissioned": "detection_commissioned", "adapted": "detection_adapted"}


def read(path: Path) -> dict:
    """A JSON file (one line and exit 2 where it is missing or not JSON)."""
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        sys.exit(f"error: cannot read {path}: {exc}")


def facts(block: dict) -> dict:
    """One method's detection block without its ROC curves: the figures the tables show."""
    areas = [c["auc"] for c in block["roc"].values() if c is not None]
    return {"false_alarms": block["false_alarms"], "healthy_runs": block["healthy_runs"],
            "false_alarms_per_hour": block["false_alarms_per_hour"], "detected": block["detected"],
            "fault_runs": block["fault_runs"], "delay_s": block["delay_s"], "to_correct_s": block["to_correct_s"],
            "correct_after_detection": block["correct_after_detection"],
            "four_class": block["four_class"]["accuracy"], "threshold": block["threshold"],
            "worst_auc": min(areas) if areas else None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reproductions", type=Path, nargs="+", required=True,
                        help="reproduction folders with a detection stage, one per seed set")
    parser.add_argument("--evaluations", type=Path, nargs="*", default=[],
                        help="qbot-lab evaluate --out files on each seed set's lab-tier detection runs, in order")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.evaluations and len(args.evaluations) != len(args.reproductions):
        sys.exit("error: give one evaluation per reproduction, or none")
    per_seed = []
    for i, folder in enumerate(args.reproductions):
        saved = read(folder / "detection.json")
        sets: dict = {}
        for protocol, methods in saved["protocols"].items():
            sets[protocol] = {"training tier": {m: facts(b) for m, b in methods.items()}}
            if protocol in saved.get("adapted", {}):
                sets[protocol]["adapted"] = {m: facts(b) for m, b in saved["adapted"][protocol].items()}
        if args.evaluations:
            evaluated = read(args.evaluations[i])
            sets["paper, evaluate"] = {name: {m: facts(b) for m, b in evaluated[key].items()}
                                       for name, key in EVALUATED.items() if key in evaluated}
        four_class = {protocol: {m: b["accuracy"] for m, b in methods.items()}
                      for protocol, methods in saved.get("baselines", {}).items()}
        per_seed.append({"reproduction": str(folder), "sets": sets, "baselines_four_class": four_class})
    write_bytes(args.out, json.dumps({"seed_sets": per_seed}, indent=1).encode())

    def seconds(spread: dict) -> str:
        return "-" if spread["median"] is None else f"{spread['median']:.1f} / {spread['p95']:.1f}"

    for protocol, sets in per_seed[0]["sets"].items():
        print(f"\n{protocol}\n")
        print("| method, detectors | false alarms | detected | delay (s), median / p95 | right class@member | "
              "four-class |")
        print("|---|---|---|---|---|---|")
        for name, methods in sets.items():
            for method in methods:
                rows = [seed["sets"][protocol][name][method] for seed in per_seed]
                accuracy = [100 * r["four_class"] for r in rows]
                print(f"| {method}, {name} | {', '.join(str(r['false_alarms']) for r in rows)} | "
                      f"{', '.join(str(r['detected']) for r in rows)} | "
                      f"{', '.join(seconds(r['delay_s']) for r in rows)} | "
                      f"{', '.join(str(r['correct_after_detection']) for r in rows)} | {np.mean(accuracy):.1f} % "
                      f"[{min(accuracy):.1f}-{max(accuracy):.1f}] |")
    print("\nfour classes, the baselines (learnt none from healthy training-tier runs)\n")
    print(f"| method | {' | '.join(per_seed[0]['baselines_four_class'])} |")
    print(f"|---|{'---|' * len(per_seed[0]['baselines_four_class'])}")
    for method in next(iter(per_seed[0]["baselines_four_class"].values()), {}):
        cells = []
        for protocol in per_seed[0]["baselines_four_class"]:
            accuracy = [100 * seed["baselines_four_class"][protocol][method] for seed in per_seed]
            cells.append(f"{np.mean(accuracy):.1f} % [{min(accuracy):.1f}-{max(accuracy):.1f}]")
        print(f"| {method} | {' | '.join(cells)} |")


if __name__ == "__main__":
    main()
