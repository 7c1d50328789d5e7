"""An operator's bits do not depend on how many threads numpy's BLAS has (qbot_lab.blas)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from qbot_lab.blas import one_thread
from qbot_lab.cav.config import CAVConfig
from qbot_lab.cav.simulate import simulate
from qbot_lab.diagnosis.operators.fir import FIRTransmissibility


def _blas_threads() -> list[int]:
    return [info["num_threads"] for info in threadpool_info() if info["user_api"] == "blas"]


def test_an_operator_has_the_same_bits_on_any_number_of_blas_threads():
    # a CAV operator of the platform's longest causal part on runs as long as its D0's: OpenBLAS splits the sums
    # of its least-squares solve (a 422 x 422 normal matrix) and of its estimate (1501 rows) across threads
    runs = simulate(CAVConfig().replace(sim={"duration": 150.0}, fault={"name": "fdi"}), [0, 1, 2])
    results = []
    for threads in (1, 2):
        with threadpool_limits(threads, user_api="blas"):
            fir = FIRTransmissibility("v4", ("v3", "v5"), d=10, r=200).fit(runs[:2])
            results.append((fir.taps_, fir.predict(runs[2])[0]))
    for name, a, b in zip(("taps", "estimate"), *results):
        assert np.array_equal(a, b, equal_nan=True), name


def test_one_thread_nests_and_gives_the_threads_back():
    before = _blas_threads()
    with one_thread():
        with one_thread():
            assert set(_blas_threads()) <= {1}
        assert set(_blas_threads()) <= {1}  # the outer caller is still inside
    assert _blas_threads() == before


def test_one_thread_limits_a_blas_loaded_after_the_package():
    # the command line enters one_thread before any command has imported numpy
    code = ("import sys\nfrom qbot_lab.blas import one_thread\nassert 'numpy' not in sys.modules\n"
            "with one_thread():\n    from threadpoolctl import threadpool_info\n"
            "    print(sorted({i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[1]"
