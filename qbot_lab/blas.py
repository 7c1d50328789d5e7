"""numpy's BLAS on one thread while qbot_lab fits and decides: the same bits on a machine of any size.

OpenBLAS splits some products' sums across its threads (a matrix-vector product along a long row, the
least-squares solver's), so with its default of a thread per core an operator's taps, and every label and
network trained on them after, changed in their last bits with the machine's cores; on a busy machine its
threads also wait for one another. The fits and estimates run inside :func:`one_thread`; torch's and MuJoCo's
threads are their own and are left as they are (``docs/benchmarks.md`` has the measurements).
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

__all__ = ["one_thread", "serial"]

_lock = threading.Lock()
_depth = 0  # how many callers, in any thread, are inside one_thread
_limiter: Any = None  # the limit in force while _depth > 0, undone by the last caller out
_controller: Any = None  # threadpoolctl's view of the loaded BLAS libraries, made once

F = TypeVar("F", bound=Callable[..., Any])


@contextmanager
def one_thread() -> Iterator[None]:
    """numpy's BLAS on one thread inside; nested or concurrent uses share one limit, lifted when the last
    leaves (so a thread that leaves early does not give the others' fits back their threads)."""
    global _depth, _limiter, _controller
    with _lock:
        if _depth == 0:
            import numpy  # noqa: F401  (its BLAS must be loaded to be found and limited)
            from threadpoolctl import ThreadpoolController

            _controller = _controller or ThreadpoolController()
            _limiter = _controller.limit(limits=1, user_api="blas")
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                _limiter.restore_original_limits()
                _limiter = None


def serial(function: F) -> F:
    """``function`` run inside :func:`one_thread`."""
    @functools.wraps(function)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        with one_thread():
            return function(*args, **kwargs)

    return wrapped  # type: ignore[return-value]
