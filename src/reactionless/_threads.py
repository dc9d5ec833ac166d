"""Run numerics single-threaded, for identical bits in any process."""

from __future__ import annotations

import functools

from threadpoolctl import threadpool_limits


def single_threaded(func):
    """Decorator: run ``func`` with BLAS and OpenMP thread pools limited to one thread.

    Every matrix here is tiny, so threads only cost; and OpenBLAS's results
    depend on its thread count. A Dask worker limits threads, the main
    process does not: without this a run would differ in the last bits
    between a serial and a parallel study, and a walk's step switching
    amplifies that into different numbers.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1):
            return func(*args, **kwargs)

    return wrapper
