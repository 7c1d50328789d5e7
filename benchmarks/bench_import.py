"""What ``import qbot_lab`` costs: the lazy facade against the first use of a name that brings torch.

    python benchmarks/bench_import.py [--repeats 9]

Starts a fresh interpreter for every measurement (so nothing is cached in the process) and prints the median and
range of the time ``import qbot_lab`` takes inside the interpreter (target: under 0.5 s, with torch, MuJoCo's
renderer and scikit-learn left unimported) and of the whole process, beside the same for the first use of
``qbot_lab.train`` (which loads the training modules and torch) and an interpreter that imports nothing.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

CASES = {
    "nothing (the interpreter's start)": "pass",
    "import qbot_lab": "import qbot_lab",
    "import qbot_lab; qbot_lab.train (torch)": "import qbot_lab; qbot_lab.train; import torch",
}


def seconds(code: str) -> tuple[float, float]:
    """Wall time of ``code`` in a fresh interpreter, measured inside it, and of the whole process."""
    timed = f"import time; t = time.perf_counter()\n{code}\nprint(time.perf_counter() - t)"
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", timed], capture_output=True, text=True, check=True)
    return float(done.stdout.split()[-1]), time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()
    heavy = subprocess.run([sys.executable, "-c", "import sys, qbot_lab; print(sorted(m for m in ('torch', "
                            "'sklearn', 'mujoco', 'cv2', 'scipy') if m in sys.modules))"],
                           capture_output=True, text=True, check=True).stdout.strip()
    print(f"heavy modules after import qbot_lab: {heavy}")
    print(f"{args.repeats} fresh interpreters each; median [range] in ms")
    for name, code in CASES.items():
        inside, process = zip(*(seconds(code) for _ in range(args.repeats)))
        print(f"{name:<42} in the interpreter {_ms(inside)}   whole process {_ms(process)}")


def _ms(times) -> str:
    return f"{1000 * statistics.median(times):7.1f} [{1000 * min(times):.1f}-{1000 * max(times):.1f}]"


if __name__ == "__main__":
    main()
