"""What fitting on one BLAS thread (qbot_lab.blas) costs and buys: the experts of a D0, fitted as qbot_lab fits
them (numpy's BLAS on one thread) and with OpenBLAS on its own threads (the limit lifted, as before), alternating.

python benchmarks/bench_blas.py --data D0 [--repeats 3] [--threads 2]

Prints each way's median wall time over ``--repeats`` fits (``fit_experts``, the whole order search) and, for the
lifted limit, whether the extended expert's coefficients equal those of one thread bit for bit, and the largest
difference. Run it on an otherwise idle machine: beside other work OpenBLAS's threads wait for one another.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from qbot_lab import blas
from qbot_lab.data.dataset import Dataset
from qbot_lab.diagnosis.expert.fitting import fit_experts


def coefficients(expert) -> np.ndarray:
    """Every operator's fitted coefficients, flattened (FIR taps; a rational operator's poles and zeros)."""
    parts = []
    for hypothesis in [*expert.hypotheses_, *expert.detectors_]:
        for operator in hypothesis.operators:
            for name in ("taps_", "a_", "b_"):
                if hasattr(operator, name):
                    parts.append(np.ravel(getattr(operator, name)))
    return np.concatenate(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="a D0 dataset folder")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2, help="OpenBLAS threads with the limit lifted")
    args = parser.parse_args()
    runs = list(Dataset(args.data))
    classes = sorted({run.label for run in runs})
    kept = blas.one_thread
    times: dict[str, list[float]] = {"one thread": [], f"{args.threads} threads": []}
    fitted = {}
    for _ in range(args.repeats):
        for way in times:
            lifted = way != "one thread"
            blas.one_thread = contextlib.nullcontext if lifted else kept  # what blas.serial calls
            try:
                with threadpool_limits(args.threads if lifted else 1, user_api="blas"):
                    start = time.perf_counter()
                    experts = fit_experts(runs, classes)["experts"]
                    times[way].append(time.perf_counter() - start)
            finally:
                blas.one_thread = kept
            fitted[way] = coefficients(experts["transmissibility_extended"])
    one, many = fitted.values()
    print(f"{len(runs)} runs of {args.data}, {args.repeats} fits each way")
    for way, seconds in times.items():
        print(f"  {way}: median {statistics.median(seconds):.1f} s ({', '.join(f'{s:.1f}' for s in seconds)})")
    ratio = statistics.median(times["one thread"]) / statistics.median(times[f"{args.threads} threads"])
    print(f"  one thread / {args.threads} threads: {ratio:.2f}")
    print(f"  the extended expert's {len(one)} coefficients: "
          + ("equal bit for bit" if np.array_equal(one, many) else
             f"{int(np.sum(one != many))} differ, by at most {np.max(np.abs(one - many)):.3g}"))


if __name__ == "__main__":
    main()
